"""``sdar bench``: benchmarks measured by command, never by timed unit tests."""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
from sdar_task_planner.arrangement import Instance
from sdar_task_planner.generators import CATEGORIES, generate
from sdar_task_planner.sdar_t import ArmState, TaskPlannerOptions, plan_next_step
from sdar_task_planner.tabletop import TabletopLimits, load_limits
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
    from .cell import load_cell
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


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def run_bench(args: argparse.Namespace) -> int:
    """Dispatch ``sdar bench`` options."""
    limits = load_limits(args.cell)
    if args.micro:
        out = micro_bench(args.cell)
    elif args.task:
        out = task_bench(limits, args.seeds)
    else:
        raise ValueError("choose a benchmark: --micro or --task")
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for key, value in out.items():
            print(f"{key}: {value}")
    return 0
