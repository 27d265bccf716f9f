"""``sdar bench --suite``: the paper's study (§V) with baselines, a report and plots.

Methods, each run on the same instances in the same run:

- ``sdar``: SDAR-T + SDAR-M with its fallbacks (the full method);
- ``sdar_t_plain``: SDAR-T + SDAR-M with the fallbacks off — plain synchronous motion
  generation only (the paper's "SDAR-T + cuRobo");
- ``baseline_plain``: the baseline task planner (an optimal single-arm plan, MFVS
  buffers, split across the two arms; :mod:`sdar_task_planner.baseline`) + plain
  motion generation (the paper's "Baseline TP + cuRobo");
- ``baseline_sdar_m``: the baseline task planner + SDAR-M (the paper's "Baseline TP +
  SDAR-M": same motion planner, so the difference is the task planner's).

Every successful plan is checked by the independent plan checker (``sdar validate``);
a plan that fails it counts as a failure. Every SDAR plan is then replayed headless in
the mesh simulation (:func:`sdar_sim_bridge.replay.replay_plan`: UR5e meshes,
Menagerie's 2F-85, friction grasps) and its contacts per class and final object errors
are reported per plan (``replay``). Execution time is the plan's makespan (summed
trajectory durations, gripper dwells included).

Cases survive each other: each (case, method) runs in its own process under a
timeout; an exception, a crash or a timeout is recorded as the case's status
(``ERROR``, ``CRASHED``, ``TIMEOUT``) with its message and time, and the suite goes
on. Every finished case is appended to ``results.jsonl`` at once (one JSON line, flushed
and synced), so an interrupted suite run again on the same directory resumes where it
stopped. Each replayed plan is kept in ``plans/<case>_<method>.json`` (``sdar-plan/1``),
so a contact or an error can be looked at again (``sdar validate``, the replay).
"""

from __future__ import annotations

import json
import multiprocessing
import multiprocessing.connection
import os
import statistics
import sys
import time
import traceback
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from sdar_task_planner.generators import GeneratorOptions

METHODS: dict[str, dict[str, Any]] = {
    "sdar": {"task": "sdar_t", "fallbacks": True, "label": "SDAR"},
    "sdar_t_plain": {"task": "sdar_t", "fallbacks": False, "label": "SDAR-T + plain MP"},
    "baseline_plain": {"task": "baseline", "fallbacks": False, "label": "Baseline TP + plain MP"},
    "baseline_sdar_m": {"task": "baseline", "fallbacks": True, "label": "Baseline TP + SDAR-M"},
}
# Methods whose plans are replayed in the mesh simulation.
REPLAYED = ("sdar",)
# Default time one (case, method) may take, planning, checking and replay together [s].
CASE_TIMEOUT = 900.0
STREAM_FORMAT = "sdar-bench-stream/1"
SUITES = ("quick", "paper", "scale", "dense")


@dataclass(frozen=True)
class Case:
    """One instance of a suite: category, object count, seed and layout.

    ``dense``: the objects packed in one block at the slot spacing (generator options
    :func:`generator_options`) instead of spread over the table. ``path``: an instance
    file (``sdar-instance/1``) planned as it is instead of a generated table.
    """

    category: str
    n: int
    seed: int
    dense: bool = False
    path: str = ""

    @property
    def name(self) -> str:
        """``R10-s0`` style name (``R10-s0-dense`` for a packed table), a file's stem."""
        if self.path:
            return Path(self.path).stem
        return f"{self.category}{self.n}-s{self.seed}" + ("-dense" if self.dense else "")


def generator_options(case: Case) -> GeneratorOptions:
    """The generator options of a case.

    A dense case is the densest table the generator builds: every slot of the block
    nearest the table's centre in use (density 1, packed) and no jitter, so neighbouring
    slots stand the largest footprint's diagonal + 6 mm apart (77 mm for the 50 mm
    boxes). Many objects are boxed in; the draws no order can solve are redrawn (about
    two in five at 12–20 objects), so every case is feasible.
    """
    from sdar_task_planner.generators import GeneratorOptions

    return (
        GeneratorOptions(density=1.0, packed=True, jitter=0.0) if case.dense else GeneratorOptions()
    )


def suite_cases(name: str) -> list[Case]:
    """The instances of a suite.

    ``quick`` (about a minute on two cores), ``paper`` (the paper's four categories: R, S
    and D at several sizes, M with 12 objects), ``scale`` (mixed and random up to 40),
    ``dense`` (random and mixed tables of 8–20 objects packed as tight as the generator
    places them, boxed-in objects included). Every instance is generated with the
    cell's grasp room: boxed-in objects occur, instances no order can solve do not.
    """
    if name == "quick":
        return [Case(c, n, 0) for c in "RSDM" for n in (6, 8, 12)]
    if name == "paper":
        cases = [Case("R", n, 0) for n in (6, 10, 14)]
        cases += [Case("S", n, 0) for n in (4, 7, 10)]
        cases += [Case("D", n, 0) for n in (7, 10, 14)]
        cases += [Case("M", 12, s) for s in range(4)]
        return cases
    if name == "scale":
        return [Case(c, n, 0) for c in "MR" for n in (20, 30, 40)]
    if name == "dense":
        return [Case(c, n, 0, dense=True) for c in "RM" for n in (8, 12, 16, 20)]
    raise ValueError(f"unknown suite {name!r}: expected one of {', '.join(SUITES)}")


INSTANCE_SUFFIXES = (".yaml", ".yml", ".json")


def file_cases(paths: Iterable[str | Path], cell_file: str | Path) -> list[Case]:
    """Cases from instance files, or from every instance file in a directory.

    Each file is loaded and checked against the cell's table here, so a bad file is
    named before any case runs. Raises ValueError for a bad file, a path that does not
    exist, a directory without instance files, or two files with the same stem (the
    case name).
    """
    from sdar_description.cell import load_cell
    from sdar_task_planner.instance_io import load_instance

    limits = load_cell(cell_file).tabletop
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.suffix in INSTANCE_SUFFIXES)
            if not found:
                raise ValueError(f"{p}: no instance files (*.yaml, *.yml, *.json) in it")
            files += found
        elif p.exists():
            files.append(p)
        else:
            raise ValueError(f"{p}: no such instance file or directory")
    cases, names = [], {}
    for f in files:
        instance = load_instance(f, limits)
        if f.stem in names:
            raise ValueError(f"{f} and {names[f.stem]}: two instances named {f.stem!r}")
        names[f.stem] = f
        cases.append(Case(instance.category or "custom", len(instance.objects), 0, path=str(f)))
    return cases


def run_case(args: tuple[str, Case, str] | tuple[str, Case, str, bool]) -> dict[str, Any]:
    """Plan one instance with one method, check the plan and, if asked, replay it.

    ``args``: cell file, case, method and (default True) whether to replay a valid plan
    of a method in :data:`REPLAYED` in the mesh simulation.
    """
    from sdar_description.cell import load_cell
    from sdar_task_planner.baseline import baseline_next_step
    from sdar_task_planner.generators import generate
    from sdar_task_planner.grasp_constraints import GraspRoom
    from sdar_task_planner.instance_io import load_instance

    from .sdar_m import MotionOptions
    from .tamp import plan_instance
    from .validate import PlanViolation, validate_plan

    cell_file, case, method = args[:3]
    replay = bool(args[3]) if len(args) > 3 else True
    spec = METHODS[method]
    cell = load_cell(cell_file)
    if case.path:
        instance = load_instance(case.path, cell.tabletop)
    else:
        instance = generate(
            case.category,
            case.n,
            case.seed,
            cell.tabletop,
            generator_options(case),
            room=GraspRoom(cell),
        )
    reference = grasp_room_reference(instance, cell)
    dual_reference = grasp_room_reference(instance, cell, swaps=True)
    t0 = time.perf_counter()
    result = plan_instance(
        instance,
        cell,
        motion_options=MotionOptions(allow_fallbacks=spec["fallbacks"]),
        seed=case.seed,
        next_step=baseline_next_step if spec["task"] == "baseline" else None,
    )
    wall = time.perf_counter() - t0
    valid, outcome = False, "not checked (planning failed)"
    document = None
    if result.success:
        document = json.loads(json.dumps(result.document(instance, cell)))
        try:
            validate_plan(instance, document, cell)
            valid, outcome = True, "valid"
        except PlanViolation as err:
            outcome = f"invalid: {err}"
    replayed = None
    if replay and method in REPLAYED and document is not None:
        from sdar_sim_bridge.replay import replay_plan

        try:
            replayed = replay_plan(document, instance, cell).to_dict()
            explain_contacts(cell, replayed)
        except Exception as err:  # recorded with the plan; the suite goes on
            replayed = {"holds": False, "error": f"{type(err).__name__}: {err}"}
    m = result.metrics
    return {
        "case": case.name,
        "category": case.category,
        "n": case.n,
        "seed": case.seed,
        "method": method,
        "success": bool(result.success and valid),
        "status": result.status,
        "message": result.message,
        "actions": m["actions"],
        "action_lower_bound": m["action_lower_bound"],
        "single_arm_actions": m["single_arm_actions"],
        "single_arm_actions_grasp_room": reference,
        "dual_arm_actions_grasp_room": dual_reference,
        "buffer_actions": m["buffer_actions"],
        "searched_actions": m["searched_actions"],
        "added_actions": m["added_actions"],
        "steps": m["steps"],
        "step_lower_bound": m["step_lower_bound"],
        "step_lower_bound_grasp_room": step_lower_bound_grasp_room(
            m["step_lower_bound"], dual_reference
        ),
        "makespan_s": m["makespan_s"],
        "plan_time_s": round(wall, 4),
        "step_plan_times_s": m["step_plan_times_s"],
        "ik_time_s": m["ik_time_s"],
        "motion_time_s": m["motion_time_s"],
        "modes": m["modes"],
        "validate": outcome,
        "replay": replayed,
        "wall_time_s": round(time.perf_counter() - t0, 3),
        # The replayed plan, written to DIR/plans/ by run_suite (not kept in the row).
        "_plan": document if replayed is not None else None,
    }


# A* nodes for the single-arm reference up to 20 objects (R16-dense needs ~90 000, about
# 15 s; larger tables stay at 5 000: no budget here proves them).
REFERENCE_BUDGET = 100_000


def grasp_room_reference(instance: Any, cell: Any, *, swaps: bool = False) -> int | None:
    """The single-arm optimum with grasp room, None if not proven in the search budget.

    ``swaps``: the fewest actions of two arms (2-cycles swapped) instead. See
    :func:`sdar_task_planner.order_search.single_arm_reference`.
    """
    from sdar_task_planner.grasp_constraints import GraspRoom
    from sdar_task_planner.order_search import single_arm_reference
    from sdar_task_planner.sdar_t import TaskPlannerOptions, dependency_graph

    opts = TaskPlannerOptions(margin=cell.tabletop.clearance)
    graph = dependency_graph(instance.objects, instance.start, instance.goal, opts)
    return single_arm_reference(
        GraspRoom(cell),
        instance.objects,
        instance.start,
        instance.goal,
        done=graph.done,
        footprint=graph.successors,
        budget=REFERENCE_BUDGET if len(instance.objects) <= 20 else 5000,
        swaps=swaps,
    )


def step_lower_bound_grasp_room(step_lower_bound: int, dual_arm_actions: int | None) -> int:
    """T_LB, or half the fewest dual-arm actions with grasp room where that is more.

    T_LB counts footprints only; on a packed table the fingers' room forces buffers it
    does not see, and no plan takes fewer steps than half its actions.
    """
    if dual_arm_actions is None:
        return step_lower_bound
    return max(step_lower_bound, -(-dual_arm_actions // 2))


def explain_contacts(cell: Any, replayed: dict[str, Any]) -> None:
    """Add the planner's view of each arm–arm and arm–table contact's deepest instant.

    At the simulated arm joints of that instant the planner's collision model (no
    objects, fingers open) gives ``planner_clearance_mm``: positive while the simulation
    has the real shapes touching means the planner's primitives miss geometry there; a
    collision there but not on the planned path, with a large ``deepest_tracking_error_rad``,
    means the arm lagged its trajectory.
    """
    from .collision import CollisionScene

    scene = None
    for kind in ("arm_arm", "arm_table"):
        c = replayed["contacts"][kind]
        if not c["count"] or c.get("deepest_q") is None:
            continue
        scene = scene or CollisionScene(cell, {})
        c["planner_clearance_mm"] = round(1000.0 * scene.min_distance(c["deepest_q"]), 2)


def failure_row(case: Case, method: str, status: str, message: str, wall: float) -> dict[str, Any]:
    """The row of a case that raised, crashed or ran out of time (zeros for every metric)."""
    return {
        "case": case.name,
        "category": case.category,
        "n": case.n,
        "seed": case.seed,
        "method": method,
        "success": False,
        "status": status,
        "message": message,
        "actions": 0,
        "action_lower_bound": 0,
        "single_arm_actions": 0,
        "single_arm_actions_grasp_room": None,
        "dual_arm_actions_grasp_room": None,
        "buffer_actions": 0,
        "searched_actions": None,
        "added_actions": {},
        "steps": 0,
        "step_lower_bound": 0,
        "step_lower_bound_grasp_room": 0,
        "makespan_s": 0.0,
        "plan_time_s": round(wall, 4),
        "step_plan_times_s": [],
        "ik_time_s": 0.0,
        "motion_time_s": 0.0,
        "modes": {},
        "validate": f"not checked ({status.lower()})",
        "replay": None,
        "wall_time_s": round(wall, 3),
    }


def case_context() -> multiprocessing.context.BaseContext:
    """Where case processes come from: a fork server, never a fork of the caller.

    The caller may have threads (an rclpy executor, a test runner's, BLAS's): a forked
    copy of a multi-threaded process can deadlock or crash (seen: a segfault in the
    garbage collector of a child forked from a process that had run rclpy). The fork
    server is a clean single-threaded process with the planner's modules imported once.
    """
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["sdar_motion_planner.evaluation"])
    return context


def _case_process(job: tuple, conn) -> None:
    """Worker process body: run one job, send its row (or the exception) back."""
    try:
        conn.send(("ok", run_case(job)))
    except BaseException as err:  # every failure of a case is its result
        conn.send(("error", f"{type(err).__name__}: {err}", traceback.format_exc(limit=3)))
    finally:
        conn.close()


def _progress(done: int, total: int, t0: float, last: str) -> None:
    width = 30
    filled = round(width * done / max(total, 1))
    elapsed = time.monotonic() - t0
    eta = elapsed / done * (total - done) if done else 0.0
    bar = "#" * filled + "-" * (width - filled)
    sys.stderr.write(
        f"\r[{bar}] {done}/{total} {elapsed:5.0f} s elapsed, ~{eta:4.0f} s left  {last:<40}"
    )
    sys.stderr.flush()


def _job_key(case: Case, method: str) -> str:
    return f"{case.name}/{method}"


def _read_stream(path: Path, header: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Rows already streamed by an interrupted run with the same settings (key → row)."""
    if not path.is_file():
        return {}
    rows: dict[str, dict[str, Any]] = {}
    with path.open() as f:
        lines = f.read().splitlines()
    try:
        first = json.loads(lines[0]) if lines else None
    except json.JSONDecodeError:
        first = None
    if first != header:
        path.replace(path.with_suffix(".jsonl.old"))  # another suite or settings: start afresh
        return {}
    for line in lines[1:]:
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by the interruption
        rows[f"{row['case']}/{row['method']}"] = row
    return rows


def _append(path: Path, record: dict[str, Any]) -> None:
    with path.open("a") as f:
        f.write(json.dumps(record) + "\n")
        f.flush()
        os.fsync(f.fileno())


def run_suite(
    name: str,
    out_dir: Path,
    *,
    cell_file: str | Path,
    workers: int | None = None,
    methods: Sequence[str] = tuple(METHODS),
    cases: Sequence[Case] | None = None,
    replay: bool = True,
    case_timeout: float = CASE_TIMEOUT,
    resume: bool = True,
) -> dict[str, Any]:
    """Run a suite in parallel processes; writes results.jsonl, results.json, report.md, plots.

    Args:
        name: suite name (:func:`suite_cases`).
        out_dir: output directory.
        cell_file: the cell.
        workers: parallel processes (default: one per core).
        methods: methods to run.
        cases: the cases (default: the suite's).
        replay: replay SDAR's plans in the mesh simulation.
        case_timeout: wall time [s] after which a (case, method) is stopped and recorded
            as ``TIMEOUT``.
        resume: keep the rows an interrupted run streamed to ``out_dir/results.jsonl``
            with the same suite, cases, methods and replay setting.
    """
    cases = list(cases) if cases is not None else suite_cases(name)
    workers = workers or max(1, (os.cpu_count() or 1))
    out_dir.mkdir(parents=True, exist_ok=True)
    stream = out_dir / "results.jsonl"
    header = {
        "format": STREAM_FORMAT,
        "suite": name,
        "cell": str(Path(cell_file).resolve()),
        "cases": [c.name for c in cases],
        "methods": list(methods),
        "replay": replay,
    }
    done = _read_stream(stream, header) if resume else {}
    if not done:
        stream.write_text(json.dumps(header) + "\n")
    jobs = [
        (str(cell_file), c, m, replay) for c in cases for m in methods if _job_key(c, m) not in done
    ]
    rows: list[dict[str, Any]] = list(done.values())
    total = len(rows) + len(jobs)
    t0 = time.monotonic()
    _progress(len(rows), total, t0, f"resumed {len(rows)}" if rows else "")
    context = case_context()
    running: dict[Any, tuple[tuple, Any, float]] = {}  # process -> (job, pipe, start)
    pending = list(jobs)
    while pending or running:
        while pending and len(running) < workers:
            job = pending.pop(0)
            parent, child = context.Pipe(duplex=False)
            proc = context.Process(target=_case_process, args=(job, child), daemon=True)
            proc.start()
            child.close()
            running[proc] = (job, parent, time.monotonic())
        multiprocessing.connection.wait(
            [conn for _, conn, _ in running.values()] + [p.sentinel for p in running], 0.5
        )
        for proc, (job, conn, start) in list(running.items()):
            _, case, method, _ = job
            wall = time.monotonic() - start
            row = None
            if conn.poll():
                try:
                    message = conn.recv()
                except (EOFError, OSError):
                    message = None
                if message and message[0] == "ok":
                    row = message[1]
                elif message:
                    row = failure_row(case, method, "ERROR", message[1], wall)
                    row["traceback"] = message[2]
            elif not proc.is_alive():
                code = proc.exitcode
                row = failure_row(case, method, "CRASHED", f"worker exited with code {code}", wall)
            elif wall > case_timeout:
                proc.kill()
                row = failure_row(
                    case, method, "TIMEOUT", f"no result after {case_timeout:g} s", wall
                )
            if row is None:
                continue
            proc.join(5)
            conn.close()
            del running[proc]
            plan = row.pop("_plan", None)
            if plan is not None:
                plans = out_dir / "plans"
                plans.mkdir(exist_ok=True)
                (plans / f"{row['case']}_{row['method']}.json").write_text(json.dumps(plan))
            rows.append(row)
            _append(stream, row)
            mark = "ok" if row["success"] else row["status"]
            _progress(len(rows), total, t0, f"{row['case']} {row['method']} {mark}")
    sys.stderr.write("\n")
    order = {m: k for k, m in enumerate(methods)}
    rows.sort(key=lambda r: (r["category"], r["n"], r["seed"], order[r["method"]]))
    summary = summarise(rows, methods)
    doc = {
        "format": "sdar-bench/1",
        "suite": name,
        "workers": workers,
        "wall_time_s": round(time.monotonic() - t0, 1),
        "resumed": len(done),
        "case_timeout_s": case_timeout,
        "methods": {m: METHODS[m]["label"] for m in methods},
        "summary": summary,
        "results": rows,
    }
    (out_dir / "results.json").write_text(json.dumps(doc, indent=2) + "\n")
    plots = make_plots(rows, methods, out_dir)
    (out_dir / "report.md").write_text(report(doc, plots))
    return doc


def _median_p95(values: Sequence[float]) -> dict[str, float | None]:
    if not values:
        return {"median": None, "p95": None}
    return {
        "median": round(statistics.median(values), 4),
        "p95": round(float(np.percentile(values, 95)), 4),
    }


def summarise(rows: Sequence[dict[str, Any]], methods: Sequence[str]) -> dict[str, Any]:
    """Success rates, action ratios, execution-time reductions, planning times."""
    by = {(r["case"], r["method"]): r for r in rows}
    cases = sorted({r["case"] for r in rows})
    out: dict[str, Any] = {"success_rate": {}, "step_plan_time_s": {}, "validated": {}}
    for m in methods:
        mine = [r for r in rows if r["method"] == m]
        out["success_rate"][m] = round(sum(r["success"] for r in mine) / max(1, len(mine)), 4)
        out["validated"][m] = sum(r["validate"] == "valid" for r in mine)
        out["step_plan_time_s"][m] = _median_p95(
            [t for r in mine if r["success"] for t in r["step_plan_times_s"]]
        )
    # Actions, baseline over SDAR, per category (both successful).
    ratios: dict[str, list[float]] = {}
    for c in cases:
        s, b = by.get((c, "sdar")), by.get((c, "baseline_sdar_m"))
        if s and b and s["success"] and b["success"] and s["actions"]:
            ratios.setdefault(s["category"], []).append(b["actions"] / s["actions"])
    out["replay"] = summarise_replays(rows)
    out["floors"] = summarise_floors([r for r in rows if r["method"] == "sdar"])
    out["actions_ratio_baseline_over_sdar"] = {
        k: {"mean": round(statistics.mean(v), 3), "min": round(min(v), 3), "cases": len(v)}
        for k, v in sorted(ratios.items())
    }
    # Execution time against SDAR: the same motion planner with the baseline task planner.
    reductions, exec_ratios = [], {m: [] for m in methods if m != "sdar"}
    for c in cases:
        s = by.get((c, "sdar"))
        if not (s and s["success"]):
            continue
        for m, ratio_list in exec_ratios.items():
            o = by.get((c, m))
            if o and o["success"] and s["makespan_s"]:
                ratio_list.append(o["makespan_s"] / s["makespan_s"])
        b = by.get((c, "baseline_sdar_m"))
        if b and b["success"] and b["makespan_s"]:
            reductions.append(1.0 - s["makespan_s"] / b["makespan_s"])
    out["execution_time_ratio_over_sdar"] = {
        m: {"mean": round(statistics.mean(v), 3), "cases": len(v)} if v else None
        for m, v in exec_ratios.items()
    }
    out["execution_time_reduction_vs_baseline_sdar_m"] = (
        {
            "mean": round(statistics.mean(reductions), 4),
            "min": round(min(reductions), 4),
            "max": round(max(reductions), 4),
            "cases": len(reductions),
        }
        if reductions
        else None
    )
    return out


CONTACT_CLASSES = ("arm_arm", "arm_table", "arm_object", "held_object")
CONTACT_LABELS = {
    "arm_arm": "arm–arm",
    "arm_table": "arm–table",
    "arm_object": "arm/gripper–other object",
    "held_object": "held object–not its landing spot",
}


def summarise_floors(rows: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """SDAR's plans against the single-arm optimum and the step lower bound (counts).

    Two references for actions: ``n + |MFVS|`` of the footprint graph, and the
    single-arm optimum with grasp room (higher on packed tables; see
    :func:`grasp_room_reference`; where it was not proven the footprint one stands in).
    Unsolved cases count against every floor.
    """
    if not rows:
        return None
    ok = [r for r in rows if r["success"]]

    searched = [r for r in ok if r.get("searched_actions") is not None]

    def grasp_ref(r: dict[str, Any]) -> int:
        return max(r["single_arm_actions"], r.get("single_arm_actions_grasp_room") or 0)

    return {
        "cases": len(rows),
        "solved": len(ok),
        "actions_within_single_arm_optimum": sum(
            r["actions"] <= r["single_arm_actions"] for r in ok
        ),
        "actions_within_grasp_room_optimum": sum(r["actions"] <= grasp_ref(r) for r in ok),
        "actions_within_grasp_room_optimum_plus_10pct": sum(
            r["actions"] <= 1.1 * grasp_ref(r) for r in ok
        ),
        "steps_within_lower_bound_plus_1": sum(r["steps"] <= r["step_lower_bound"] + 1 for r in ok),
        "steps_within_grasp_room_lower_bound_plus_1": sum(
            r["steps"] <= r.get("step_lower_bound_grasp_room", r["step_lower_bound"]) + 1
            for r in ok
        ),
        # Over the solved plans whose session searched an order from the start table.
        "searched_actions": sum(r["searched_actions"] for r in searched),
        "actions": sum(r["actions"] for r in searched),
        "added_actions": _summed(r["added_actions"] for r in searched),
    }


def _summed(counts: Iterable[Mapping[str, int]]) -> dict[str, int]:
    """Per-key sums of several counts, largest first."""
    out: dict[str, int] = {}
    for c in counts:
        for k, v in c.items():
            out[k] = out.get(k, 0) + v
    return dict(sorted(out.items(), key=lambda kv: (-kv[1], kv[0])))


def summarise_replays(rows: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """Totals over the replayed plans: plans that hold, contacts per class, worst errors."""
    replays = [r["replay"] for r in rows if r.get("replay")]
    if not replays:
        return None
    ok = [p for p in replays if "error" not in p]
    return {
        "plans": len(replays),
        "holds": sum(bool(p.get("holds")) for p in replays),
        "errors": len(replays) - len(ok),
        "contacts": {k: sum(p["contacts"][k]["count"] for p in ok) for k in CONTACT_CLASSES},
        "plans_with_contacts": sum(p["contact_count"] > 0 for p in ok),
        "deepest_mm": max(
            (p["contacts"][k]["deepest_mm"] for p in ok for k in CONTACT_CLASSES), default=0.0
        ),
        "worst_position_error_mm": max((p["worst_position_error_mm"] for p in ok), default=0.0),
        "worst_angle_error_rad": max((p["worst_angle_error_rad"] for p in ok), default=0.0),
        "objects_off_goal": sum(
            o["position_mm"] > 5.0 or o["angle_rad"] > 0.05
            for p in ok
            for o in p["objects"].values()
        ),
        "objects": sum(len(p["objects"]) for p in ok),
        "sim_time_s": round(sum(p["sim_time_s"] for p in ok), 1),
        "replay_wall_time_s": round(sum(p["wall_time_s"] for p in ok), 1),
    }


def _contact_cell(c: dict[str, Any]) -> str:
    if not c["count"]:
        return "0"
    text = f"{c['count']} (t {c['first_time_s']} s, {c['deepest_mm']} mm"
    if c.get("planner_clearance_mm") is not None:
        text += f"; planner clearance there {c['planner_clearance_mm']} mm"
    if c.get("deepest_tracking_error_rad") is not None:
        text += f", lag {c['deepest_tracking_error_rad']} rad"
    return text + ")"


def replay_report(doc: dict[str, Any]) -> list[str]:
    """report.md's section on the mesh-simulation replays."""
    rs = doc["summary"].get("replay")
    if not rs:
        return []
    lines = [
        "",
        "## Replay in the mesh simulation",
        "",
        "Every SDAR plan replayed headless in MuJoCo on the real shapes (UR5e meshes, "
        "Menagerie's 2F-85, objects held by friction); contacts counted as episodes over "
        "every physics step (first time, deepest penetration); final errors against the goal. "
        "Floor: 0 contacts, every object within 5 mm / 0.05 rad. For arm–arm and arm–table "
        "contacts, the planner's collision model at the simulated joints of the deepest "
        "instant: a positive clearance there means the planner's primitives miss the "
        "geometry that touched; lag is the joint tracking error at that instant.",
        "",
        f"- Plans replayed: {rs['plans']}; holding the floor: {rs['holds']}"
        + (f"; replay errors: {rs['errors']}" if rs["errors"] else "")
        + ".",
        "- Contacts: "
        + ", ".join(f"{CONTACT_LABELS[k]} {v}" for k, v in rs["contacts"].items())
        + f" (in {rs['plans_with_contacts']} plans, deepest {rs['deepest_mm']} mm).",
        f"- Final errors: worst {rs['worst_position_error_mm']} mm / "
        f"{rs['worst_angle_error_rad']} rad; {rs['objects_off_goal']} of {rs['objects']} "
        "objects outside 5 mm / 0.05 rad.",
        f"- Simulated {rs['sim_time_s']} s in {rs['replay_wall_time_s']} s of wall time.",
        "",
        "| case | holds | "
        + " | ".join(CONTACT_LABELS[k] for k in CONTACT_CLASSES)
        + " | worst error [mm / rad] | max slip [mm] | tracking [rad] |",
        "|---|---|" + "---|" * len(CONTACT_CLASSES) + "---|---|---|",
    ]
    for r in doc["results"]:
        p = r.get("replay")
        if not p:
            continue
        if "error" in p:
            lines.append(f"| {r['case']} | no | replay failed: {p['error']} |")
            continue
        slip = max(p["grasp_slip_mm"], default=0.0)
        lines.append(
            f"| {r['case']} | {'yes' if p['holds'] else 'no'} | "
            + " | ".join(_contact_cell(p["contacts"][k]) for k in CONTACT_CLASSES)
            + f" | {p['worst_position_error_mm']} / {p['worst_angle_error_rad']} | {slip} | "
            f"{p['tracking_error_rad']} |"
        )
    pairs = sorted(
        {
            (r["case"], k, pair)
            for r in doc["results"]
            if r.get("replay") and "contacts" in r["replay"]
            for k in CONTACT_CLASSES
            for pair in r["replay"]["contacts"][k]["pairs"]
        }
    )
    if pairs:
        lines += ["", "Contact pairs (bodies):", ""]
        lines += [f"- {c} {CONTACT_LABELS[k]}: {pair}" for c, k, pair in pairs]
    return lines


def make_plots(rows: Sequence[dict[str, Any]], methods: Sequence[str], out: Path) -> list[str]:
    """The paper's figures as PNGs; returns their file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [METHODS[m]["label"] for m in methods]
    cases = sorted({(r["category"], r["n"], r["case"]) for r in rows})
    cases = [c for _, _, c in cases]
    by = {(r["case"], r["method"]): r for r in rows}
    files = []

    fig, ax = plt.subplots(figsize=(7, 3.5))
    rates = [
        100 * np.mean([r["success"] for r in rows if r["method"] == m] or [0]) for m in methods
    ]
    ax.bar(labels, rates, color="C0")
    ax.set_ylabel("success [%]")
    ax.set_ylim(0, 105)
    ax.set_title("Success rate (plan found and passes sdar validate)")
    ax.tick_params(axis="x", labelrotation=15)
    files.append(_save(fig, out / "success_rate.png"))

    fig, ax = plt.subplots(figsize=(6, 3.5))
    cats = sorted({r["category"] for r in rows})
    data = []
    for cat in cats:
        vals = []
        for c in cases:
            s, b = by.get((c, "sdar")), by.get((c, "baseline_sdar_m"))
            if s and b and s["category"] == cat and s["success"] and b["success"]:
                vals.append(b["actions"] / max(1, s["actions"]))
        data.append(vals or [np.nan])
    ax.boxplot(data, tick_labels=cats)
    ax.axhline(1.0, color="r", ls="--", lw=1)
    ax.set_ylabel("actions: baseline / SDAR")
    ax.set_title("Action-count ratio by category (Fig. 7)")
    files.append(_save(fig, out / "actions_ratio.png"))

    fig, ax = plt.subplots(figsize=(max(7, 0.6 * len(cases)), 4))
    width = 0.8 / len(methods)
    x = np.arange(len(cases))
    for k, m in enumerate(methods):
        vals = [
            by[(c, m)]["makespan_s"] if (c, m) in by and by[(c, m)]["success"] else 0.0
            for c in cases
        ]
        ax.bar(x + k * width, vals, width, label=METHODS[m]["label"])
    ax.set_xticks(x + 0.4 - width / 2, cases, rotation=60, fontsize=7)
    ax.set_ylabel("execution time [s]")
    ax.set_title("Execution time per case (Fig. 5; missing bar = failed)")
    ax.legend(fontsize=7)
    files.append(_save(fig, out / "execution_time.png"))

    fig, ax = plt.subplots(figsize=(7, 3.5))
    others = [m for m in methods if m != "sdar"]
    data = []
    for m in others:
        vals = [
            by[(c, m)]["makespan_s"] / by[(c, "sdar")]["makespan_s"]
            for c in cases
            if (c, m) in by
            and (c, "sdar") in by
            and by[(c, m)]["success"]
            and by[(c, "sdar")]["success"]
        ]
        data.append(vals or [np.nan])
    if others:  # nothing to compare with when SDAR runs alone
        ax.boxplot(data, tick_labels=[METHODS[m]["label"] for m in others])
    ax.axhline(1.0, color="r", ls="--", lw=1)
    ax.set_ylabel("execution time / SDAR's")
    ax.set_title("Execution-time ratios (Fig. 8)")
    ax.tick_params(axis="x", labelrotation=10)
    files.append(_save(fig, out / "execution_time_ratio.png"))

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ik = [sum(r["ik_time_s"] for r in rows if r["method"] == m) for m in methods]
    motion = [sum(r["motion_time_s"] for r in rows if r["method"] == m) for m in methods]
    total = [sum(r["plan_time_s"] for r in rows if r["method"] == m) for m in methods]
    rest = [max(0.0, t - a - b) for t, a, b in zip(total, ik, motion, strict=True)]
    ax.bar(labels, ik, label="batched IK (sub-task selection)")
    ax.bar(labels, motion, bottom=ik, label="paths + timing")
    ax.bar(
        labels,
        rest,
        bottom=[a + b for a, b in zip(ik, motion, strict=True)],
        label="task planning, grasps, checks",
    )
    ax.set_ylabel("planning time, summed over cases [s]")
    ax.set_title("Planning-time breakdown")
    ax.legend(fontsize=7)
    ax.tick_params(axis="x", labelrotation=15)
    files.append(_save(fig, out / "planning_time.png"))
    return files


def _save(fig, path: Path) -> str:
    fig.savefig(path, dpi=110, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path.name


def report(doc: dict[str, Any], plots: Sequence[str]) -> str:
    """report.md: the tables and claims of the study, with the plots."""
    s = doc["summary"]
    methods = list(doc["methods"])
    lines = [
        f"# SDAR evaluation — suite `{doc['suite']}`",
        "",
        f"{len({r['case'] for r in doc['results']})} instances × {len(methods)} methods, "
        f"{doc['workers']} worker processes, {doc['wall_time_s']} s wall. Every plan is "
        "checked by `sdar validate`; a plan that fails it counts as a failure. Execution "
        "time = the plan's makespan (summed trajectory durations, gripper dwells included).",
        "",
        "| method | success | validated plans | step planning time median / p95 [s] |",
        "|---|---|---|---|",
    ]
    for m in methods:
        t = s["step_plan_time_s"][m]
        times = f"{t['median']} / {t['p95']}" if t["median"] is not None else "—"
        lines.append(
            f"| {doc['methods'][m]} | {100 * s['success_rate'][m]:.0f} % | "
            f"{s['validated'][m]} | {times} |"
        )
    red = s["execution_time_reduction_vs_baseline_sdar_m"]
    lines += ["", "## Claims", ""]
    if red:
        lines.append(
            f"- Execution time, SDAR vs the baseline task planner with the same motion "
            f"planner (SDAR-M): {100 * red['mean']:.0f} % shorter on average over "
            f"{red['cases']} cases (range {100 * red['min']:.0f} % to {100 * red['max']:.0f} %; "
            "the paper reports over 60 % against its baseline)."
        )
    for cat, v in s["actions_ratio_baseline_over_sdar"].items():
        lines.append(
            f"- Actions, baseline / SDAR, category {cat}: mean {v['mean']}, min {v['min']} "
            f"({v['cases']} cases)."
        )
    for m, v in s["execution_time_ratio_over_sdar"].items():
        if v:
            lines.append(
                f"- Execution time of {doc['methods'][m]} / SDAR: mean {v['mean']} "
                f"({v['cases']} cases both solved)."
            )
    f = s.get("floors")
    if f:
        lines.append(
            f"- SDAR against the bounds ({f['solved']} of {f['cases']} solved): actions ≤ "
            f"single-arm optimum n + |MFVS| on {f['actions_within_single_arm_optimum']}, ≤ the "
            f"single-arm optimum with grasp room on {f['actions_within_grasp_room_optimum']} "
            f"(≤ it + 10 % on {f['actions_within_grasp_room_optimum_plus_10pct']}); steps ≤ "
            f"T_LB + 1 on {f['steps_within_lower_bound_plus_1']} (≤ the step bound with grasp "
            f"room + 1 on {f.get('steps_within_grasp_room_lower_bound_plus_1', '–')}: half "
            "the fewest dual-arm actions, where that is more than T_LB)."
        )
        if f.get("added_actions"):
            why = ", ".join(f"{k} {v}" for k, v in f["added_actions"].items())
            lines.append(
                f"- Actions of the solved plans that searched an order: {f['actions']}, of which "
                f"{f['actions'] - f['searched_actions']} beyond SDAR-T's order searched from "
                f"the start table ({f['searched_actions']}); by reason: {why}."
            )
    t = s["step_plan_time_s"]["sdar"]
    if t["median"] is not None:
        lines.append(
            f"- SDAR planning time per dual-arm step: median {t['median']} s, p95 {t['p95']} s "
            "(the paper: about 5.7 s with cuRobo on an RTX 4090)."
        )
    wins = [
        r
        for r in doc["results"]
        if r["method"] == "baseline_sdar_m"
        and r["success"]
        and any(
            o["case"] == r["case"]
            and o["method"] == "sdar"
            and o["success"]
            and (o["actions"] > r["actions"] or o["makespan_s"] > r["makespan_s"])
            for o in doc["results"]
        )
    ]
    if wins:
        lines.append(
            "- Where the baseline wins (fewer actions or shorter execution than SDAR): "
            + ", ".join(r["case"] for r in wins)
            + "."
        )
    failures = [r for r in doc["results"] if not r["success"]]
    lines += ["", "## Per case", ""]
    lines += [
        "| case | method | success | actions (LB) | steps (LB) | execution [s] | "
        "planning [s] | modes | status |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in doc["results"]:
        modes = ", ".join(f"{k[:4]} {v}" for k, v in r["modes"].items() if v)
        lines.append(
            f"| {r['case']} | {doc['methods'][r['method']]} | {'yes' if r['success'] else 'no'} "
            f"| {r['actions']} ({r['action_lower_bound']}) | {r['steps']} "
            f"({r['step_lower_bound']}) | {r['makespan_s']:.1f} | {r['plan_time_s']:.1f} | "
            f"{modes} | {r['status']} |"
        )
    if failures:
        lines += ["", "## Failures", ""]
        lines += [
            f"- {r['case']} {doc['methods'][r['method']]}: {r['status']} — "
            f"{r['message'] or r['validate']}"
            for r in failures
        ]
    lines += replay_report(doc)
    lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in plots] + [""]
    return "\n".join(lines)
