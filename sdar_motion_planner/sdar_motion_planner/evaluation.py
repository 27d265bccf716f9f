"""``sdar bench --suite``: the paper's study (§V), its instances, methods and one case.

Methods, each run on the same instances in the same run:

- ``sdar``: SDAR-T + SDAR-M with its fallbacks (the full method);
- ``sdar_t_plain``: SDAR-T + SDAR-M with the fallbacks off — plain synchronous motion
  generation only (the paper's "SDAR-T + cuRobo");
- ``baseline_plain``: the baseline task planner (an optimal single-arm plan, MFVS
  buffers, split across the two arms; :mod:`sdar_task_planner.baseline`) + plain
  motion generation (the paper's "Baseline TP + cuRobo");
- ``baseline_sdar_m``: the baseline task planner + SDAR-M (the paper's "Baseline TP +
  SDAR-M": same motion planner, so the difference is the task planner's);
- ``sdar_async``: the SDAR plan made asynchronous (:mod:`.async_schedule`, per-arm
  timelines, ``sdar-timelines/1``); its row keeps the synchronous plan's makespan
  (``synchronous_makespan_s``) beside its own, so both are of the same plan.

Every successful plan is checked by the independent plan checker (``sdar validate``);
a plan that fails it counts as a failure. Every SDAR plan is then replayed headless in
the mesh simulation (:func:`sdar_sim_bridge.replay.replay_plan`: UR5e meshes,
Menagerie's 2F-85, friction grasps) and its contacts per class and final object errors
are reported per plan (``replay``). Execution time is the plan's makespan (summed
trajectory durations, gripper dwells included).

Running a suite's cases in processes is :mod:`.evaluation_runner`; its summary and
report are :mod:`.evaluation_summary` and :mod:`.evaluation_report`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .references import cached_references, step_lower_bound_grasp_room

if TYPE_CHECKING:
    from sdar_task_planner.generators import GeneratorOptions


METHODS: dict[str, dict[str, Any]] = {
    "sdar": {"task": "sdar_t", "fallbacks": True, "label": "SDAR"},
    "sdar_t_plain": {"task": "sdar_t", "fallbacks": False, "label": "SDAR-T + plain MP"},
    "baseline_plain": {"task": "baseline", "fallbacks": False, "label": "Baseline TP + plain MP"},
    "baseline_sdar_m": {"task": "baseline", "fallbacks": True, "label": "Baseline TP + SDAR-M"},
    "sdar_async": {
        "task": "sdar_t",
        "fallbacks": True,
        "asynchronous": True,
        "label": "SDAR async",
    },
}
# The paper's four, run when no --methods are given (sdar_async on request).
DEFAULT_METHODS = ("sdar", "sdar_t_plain", "baseline_plain", "baseline_sdar_m")
# Methods whose plans are replayed in the mesh simulation.
REPLAYED = ("sdar", "sdar_async")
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


def case_instance(case: Case, cell: Any) -> Any:
    """The table of a case: its instance file, or generated with the cell's grasp room."""
    from sdar_task_planner.generators import generate
    from sdar_task_planner.grasp_constraints import GraspRoom
    from sdar_task_planner.instance_io import load_instance

    if case.path:
        return load_instance(case.path, cell.tabletop)
    options = generator_options(case)
    return generate(case.category, case.n, case.seed, cell.tabletop, options, room=GraspRoom(cell))


def run_case(args: tuple) -> dict[str, Any]:
    """Plan one instance with one method, check the plan and, if asked, replay it.

    ``args``: cell file, case, method, (default True) whether to replay a valid plan
    of a method in :data:`REPLAYED` in the mesh simulation and (default none) a
    directory where the case's grasp-room optima are kept for its other methods
    (:func:`cached_references`).
    """
    from sdar_description.cell import load_cell
    from sdar_task_planner.baseline import baseline_next_step

    from .sdar_m import MotionOptions
    from .tamp import plan_instance
    from .validate import PlanViolation, validate_plan

    cell_file, case, method = args[:3]
    replay = bool(args[3]) if len(args) > 3 else True
    cache = Path(args[4]) if len(args) > 4 and args[4] else None
    spec = METHODS[method]
    cell = load_cell(cell_file)
    instance = case_instance(case, cell)
    refs = cached_references(instance, cell_file, cell, cache)
    t0, cpu0 = time.perf_counter(), time.process_time()
    result = plan_instance(
        instance,
        cell,
        motion_options=MotionOptions(allow_fallbacks=spec["fallbacks"]),
        seed=case.seed,
        next_step=baseline_next_step if spec["task"] == "baseline" else None,
    )
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    valid, outcome = False, "not checked (planning failed)"
    document = None
    schedule_time = 0.0
    if result.success:
        document = json.loads(json.dumps(result.document(instance, cell)))
        if spec.get("asynchronous"):
            from .async_schedule import make_asynchronous

            cpu0 = time.process_time()
            document = make_asynchronous(document, instance, cell)
            schedule_time = document["timelines"]["schedule_time_s"]
            cpu += time.process_time() - cpu0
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
    m = dict(result.metrics)
    if document is not None and spec.get("asynchronous"):
        m.update(
            {k: document["metrics"][k] for k in ("makespan_s", "arm_idle_fraction")},
            synchronous_makespan_s=document["metrics"]["synchronous_makespan_s"],
        )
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
        "single_arm_actions_grasp_room": refs.single_arm,
        "dual_arm_actions_grasp_room": refs.dual_arm,
        # What A* proved at least (the optimum where it was found): a lower bound.
        "single_arm_actions_grasp_room_bound": refs.single_arm_bound,
        "dual_arm_actions_grasp_room_bound": refs.dual_arm_bound,
        "buffer_actions": m["buffer_actions"],
        "searched_actions": m["searched_actions"],
        "added_actions": m["added_actions"],
        "steps": m["steps"],
        "step_lower_bound": m["step_lower_bound"],
        "step_lower_bound_grasp_room": step_lower_bound_grasp_room(
            m["step_lower_bound"],
            refs.dual_arm if refs.dual_arm is not None else refs.dual_arm_bound,
        ),
        "makespan_s": m["makespan_s"],
        "synchronous_makespan_s": m.get("synchronous_makespan_s", m["makespan_s"]),
        "arm_idle_fraction": m["arm_idle_fraction"],
        "blocks": len(document["steps"]) if document is not None else None,
        "schedule_time_s": schedule_time,
        "plan_time_s": round(wall + schedule_time, 4),
        # CPU time of this process over the same span: below plan_time_s when other
        # processes had the CPU (the step times are wall-clock, so they grew with it).
        "plan_cpu_s": round(cpu, 4),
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
        "single_arm_actions_grasp_room_bound": None,
        "dual_arm_actions_grasp_room_bound": None,
        "buffer_actions": 0,
        "searched_actions": None,
        "added_actions": {},
        "steps": 0,
        "step_lower_bound": 0,
        "step_lower_bound_grasp_room": 0,
        "makespan_s": 0.0,
        "synchronous_makespan_s": 0.0,
        "arm_idle_fraction": None,
        "blocks": None,
        "schedule_time_s": 0.0,
        "plan_time_s": round(wall, 4),
        "plan_cpu_s": None,
        "step_plan_times_s": [],
        "ik_time_s": 0.0,
        "motion_time_s": 0.0,
        "modes": {},
        "validate": f"not checked ({status.lower()})",
        "replay": None,
        "wall_time_s": round(wall, 3),
    }
