"""``sdar bench``: benchmarks measured by command, never by timed unit tests."""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
from sdar_description.tabletop import TabletopLimits, load_limits
from sdar_task_planner.arrangement import Instance
from sdar_task_planner.generators import CATEGORIES, generate
from sdar_task_planner.sdar_t import ArmState, TaskPlannerOptions, plan_next_step
from sdar_task_planner.task_only import plan_task_only


def _has_two_cycle(instance: Instance, options: TaskPlannerOptions) -> bool:
    from sdar_task_planner.dependency_graph import build_dependency_graph, classify

    g = build_dependency_graph(
        instance.objects, instance.start, instance.goal, margin=options.margin
    )
    return any(len(c) == 2 for c in classify(g).cycles)


def _big_limits(limits: TabletopLimits, n: int) -> TabletopLimits:
    """A larger table for the n = 100 next-step timing (the cell's holds ~50 objects)."""
    scale = max(1.0, (n / 40.0) ** 0.5)
    return TabletopLimits(
        x_range=(limits.x_range[0] * scale, limits.x_range[1] * scale),
        y_range=(limits.y_range[0] * scale, limits.y_range[1] * scale),
        max_grasp_width=limits.max_grasp_width,
        min_grasp_width=limits.min_grasp_width,
        min_height=limits.min_height,
        max_height=limits.max_height,
        clearance=limits.clearance,
    )


def task_bench(limits: TabletopLimits, seeds: int) -> dict:
    """SDAR-T in the symbolic model over every category, 6–40 objects."""
    options = TaskPlannerOptions(margin=limits.clearance)
    rows = []
    for category in CATEGORIES:
        for n in (6, 8, 10, 12, 16, 20, 30, 40):
            for seed in range(seeds):
                inst = generate(category, n, seed, limits)
                res = plan_task_only(inst, limits, options=options, rng=np.random.default_rng(seed))
                b = res.bounds
                rows.append(
                    {
                        "category": category,
                        "n": n,
                        "seed": seed,
                        "success": res.success,
                        "actions": res.actions,
                        "single_arm_actions": b.single_arm_actions,
                        "steps": len(res.steps),
                        "step_lower_bound": b.step_lower_bound,
                        "two_cycle": _has_two_cycle(inst, options),
                        "pure_cycle": category == "S",
                    }
                )
    timing = {}
    for n in (20, 100):
        lim = _big_limits(limits, n) if n > 40 else limits
        samples = []
        for seed in range(seeds):
            # Symbolic timing (no grasp room) on a larger table for n = 100.
            inst = generate("M" if n <= 40 else "R", n, seed, lim)
            opts = TaskPlannerOptions(margin=lim.clearance)
            t0 = time.perf_counter()
            plan_next_step(inst.objects, inst.start, inst.goal, ArmState(), ArmState(), opts)
            samples.append(time.perf_counter() - t0)
        timing[str(n)] = {
            "median_ms": 1e3 * statistics.median(samples),
            "max_ms": 1e3 * max(samples),
        }
    ok = [r for r in rows if r["success"]]
    within = [r for r in ok if r["steps"] <= r["step_lower_bound"] + 1]
    return {
        "instances": len(rows),
        "success": len(ok),
        "actions_never_above_single_arm": all(r["actions"] <= r["single_arm_actions"] for r in ok),
        "two_cycle_instances": sum(r["two_cycle"] for r in ok),
        "two_cycle_strictly_fewer": sum(
            r["two_cycle"] and r["actions"] < r["single_arm_actions"] for r in ok
        ),
        "steps_within_lb_plus_1_fraction": len(within) / max(1, len(ok)),
        "steps_equal_lb_on_single_cycle": all(
            r["steps"] == r["step_lower_bound"] for r in ok if r["pure_cycle"]
        ),
        "next_step_time": timing,
    }


def micro_bench(cell_file, *, repeats: int = 3) -> dict:
    """Kinematics and collision throughput on one core (best of ``repeats``)."""
    from sdar_description.cell import load_cell

    from .collision import CollisionScene
    from .ur_kinematics import DH, forward_kinematics, inverse_kinematics

    cell = load_cell(cell_file)
    rng = np.random.default_rng(0)
    dh = DH(cell.dh_d, cell.dh_a, cell.dh_alpha)
    targets = forward_kinematics(dh, rng.uniform(-np.pi, np.pi, (20000, 6)))
    ik_best = min(_timed(lambda: inverse_kinematics(dh, targets)) for _ in range(repeats))
    instance = generate("M", 12, 0, cell.tabletop)
    scene = CollisionScene(cell, instance.objects)
    scene.set_object_poses(instance.start)
    # States around home and across the workspace, as the planners query them.
    lo, hi = cell.planning_bounds()
    qs = np.concatenate(
        [cell.home_q + rng.normal(0, 0.3, (4000, 12)), rng.uniform(lo, hi, (1000, 12))]
    )
    col_best = min(_timed(lambda: scene.in_collision_batch(qs)) for _ in range(repeats))
    return {
        "ik_queries_per_s": round(len(targets) / ik_best),
        "ik_branches_per_query": 8,
        "collision_checks_per_s": round(len(qs) / col_best),
        "collision_objects": len(instance.objects),
        "collision_pairs": len(scene.pair_index),
        "threads": 1,
    }


def _motion_case(args: tuple[str, str, int, int]) -> dict:
    import json as _json

    from sdar_description.cell import load_cell
    from sdar_task_planner.grasp_constraints import GraspRoom

    from .tamp import plan_instance
    from .validate import PlanViolation, validate_plan

    cell_file, category, n, seed = args
    cell = load_cell(cell_file)
    instance = generate(category, n, seed, cell.tabletop, room=GraspRoom(cell))
    result = plan_instance(instance, cell, seed=seed)
    valid, violation = False, ""
    if result.success:
        try:
            validate_plan(instance, _json.loads(_json.dumps(result.document(instance, cell))), cell)
            valid = True
        except PlanViolation as err:
            violation = str(err)
    m = result.metrics
    return {
        "category": category,
        "n": n,
        "seed": seed,
        "success": result.success,
        "valid": valid,
        "violation": violation,
        "message": result.message,
        "steps": m["steps"],
        "step_lower_bound": m["step_lower_bound"],
        "actions": m["actions"],
        "modes": m["modes"],
        "makespan_s": m["makespan_s"],
        "plan_time_s": m["plan_time_s"],
        "ik_time_s": m["ik_time_s"],
        "step_plan_times_s": m["step_plan_times_s"],
        "step_arms": [len(s.moves) for s in result.steps],
    }


def motion_bench(cell_file, seeds: int, workers: int) -> dict:
    """SDAR-M over every category with 6–16 objects, every plan checked by the validator."""
    from concurrent.futures import ProcessPoolExecutor

    cases = [
        (str(cell_file), c, n, s)
        for c in CATEGORIES
        for n in (6, 8, 10, 12, 14, 16)
        for s in range(seeds)
    ]
    from .evaluation_runner import case_context

    with ProcessPoolExecutor(max_workers=workers, mp_context=case_context()) as pool:
        rows = list(pool.map(_motion_case, cases))
    steps = [t for r in rows for t in r["step_plan_times_s"]]
    dual = [
        t
        for r in rows
        for t, arms in zip(r["step_plan_times_s"], r["step_arms"], strict=True)
        if arms == 2
    ]
    ik = sum(r["ik_time_s"] for r in rows)
    total = sum(r["plan_time_s"] for r in rows)
    per_category = {}
    for c in CATEGORIES:
        mine = [r for r in rows if r["category"] == c]
        n_steps = sum(r["steps"] for r in mine)
        per_category[c] = {
            "instances": len(mine),
            "success": sum(r["valid"] for r in mine),
            "steps": n_steps,
            "untangled_steps": sum(r["modes"].get("untangled", 0) for r in mine),
            "sequential_steps": sum(r["modes"].get("sequential", 0) for r in mine),
        }
    return {
        "instances": len(rows),
        "success_and_valid": sum(r["valid"] for r in rows),
        "failures": [
            {k: r[k] for k in ("category", "n", "seed", "message", "violation")}
            for r in rows
            if not r["valid"]
        ],
        "step_plan_time_s": {
            "median": statistics.median(steps),
            "p95": float(np.percentile(steps, 95)),
            "max": max(steps),
        },
        "dual_arm_step_plan_time_s": {
            "steps": len(dual),
            "median": statistics.median(dual) if dual else None,
            "p95": float(np.percentile(dual, 95)) if dual else None,
        },
        "ik_share_of_planning": ik / total if total else 0.0,
        "ik_time_per_step_s": ik / len(steps),
        "steps": len(steps),
        "fallbacks_per_category": per_category,
    }


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def run_bench(args: argparse.Namespace) -> int:
    """Dispatch ``sdar bench`` options."""
    limits = load_limits(args.cell)
    workers = args.workers or 2
    if args.suite and args.instances:
        raise ValueError("choose --suite NAME or --instances PATH..., not both")
    if args.suite or args.instances:
        from .evaluation import DEFAULT_METHODS, METHODS, file_cases
        from .evaluation_runner import run_suite

        methods = tuple(m for m in (args.methods or "").split(",") if m) or DEFAULT_METHODS
        unknown = [m for m in methods if m not in METHODS]
        if unknown:
            raise ValueError(f"unknown method(s) {unknown}: expected some of {list(METHODS)}")
        cases = file_cases(args.instances, args.cell) if args.instances else None
        doc = run_suite(
            args.suite or "instances",
            args.out,
            cell_file=args.cell,
            workers=args.workers,
            methods=methods,
            cases=cases,
        )
        s = doc["summary"]
        resumed = f", {doc['resumed']} resumed" if doc["resumed"] else ""
        print(
            f"wrote {args.out}/results.json, results.jsonl, report.md and plots "
            f"({doc['wall_time_s']} s{resumed})"
        )
        for method, rate in s["success_rate"].items():
            print(f"{doc['methods'][method]}: success {100 * rate:.0f} %")
        rs = s.get("replay")
        if rs:
            contacts = ", ".join(f"{k} {v}" for k, v in rs["contacts"].items())
            print(
                f"mesh-simulation replay: {rs['holds']}/{rs['plans']} plans hold "
                f"(contacts: {contacts}; worst error {rs['worst_position_error_mm']} mm / "
                f"{rs['worst_angle_error_rad']} rad)"
            )
        failed = [r for r in doc["results"] if r["status"] in ("ERROR", "CRASHED", "TIMEOUT")]
        if failed:
            print(f"{len(failed)} case(s) failed to run: see report.md")
        red = s["execution_time_reduction_vs_baseline_sdar_m"]
        if red:
            print(
                f"execution time vs baseline TP + SDAR-M: {100 * red['mean']:.0f} % shorter "
                f"({red['cases']} cases)"
            )
        return 0
    if args.micro:
        out = micro_bench(args.cell)
    elif args.motion:
        out = motion_bench(args.cell, args.seeds, workers)
    elif args.task:
        out = task_bench(limits, args.seeds)
    else:
        raise ValueError(
            "choose a benchmark: --micro, --task, --motion, --suite NAME or --instances PATH..."
        )
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for key, value in out.items():
            print(f"{key}: {value}")
    return 0
