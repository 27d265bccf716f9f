"""``sdar``: the offline command line of the suite (no ROS needed).

Subcommands: ``generate``, ``plan`` (``--task-only`` for SDAR-T alone),
``validate`` and ``bench``. Every subcommand exits non-zero with a one-line reason on bad input.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import numpy as np
from sdar_description.config_paths import default_cell_file
from sdar_description.tabletop import cell_summary, joint_names, load_cell_yaml, load_limits
from sdar_task_planner.atomic_io import check_writable
from sdar_task_planner.compact_trajectory import add_subcommand as add_compact_subcommand
from sdar_task_planner.generators import CATEGORIES, GeneratorOptions, generate
from sdar_task_planner.instance_io import load_instance, save_instance
from sdar_task_planner.plan_format import plan_document, write_plan
from sdar_task_planner.sdar_t import TaskPlannerOptions
from sdar_task_planner.task_only import plan_task_only

from . import figures, plan_recording, viewer
from .evaluation import SUITES


class CliError(Exception):
    """A one-line reason to exit non-zero."""


def cmd_generate(args: argparse.Namespace) -> int:
    """``sdar generate``: write a generated instance the cell's gripper can solve."""
    from sdar_description.cell import load_cell
    from sdar_task_planner.grasp_constraints import GraspRoom

    cell = load_cell(args.cell)
    _check_out(args.out)
    options = GeneratorOptions(
        density=args.density,
        packed=args.packed,
        cylinder_fraction=args.cylinders,
        allow_boxed_in=not args.no_boxed_in,
    )
    instance = generate(
        args.category, args.objects, args.seed, cell.tabletop, options, room=GraspRoom(cell)
    )
    save_instance(instance, args.out)
    print(f"wrote {args.out}: {instance.name}, {len(instance.objects)} objects")
    return 0


def task_only_document(instance, limits, cell_file: Path, seed: int) -> tuple[dict, bool]:
    """Plan an instance with SDAR-T alone and build its ``sdar-plan/1`` document."""
    from sdar_description.cell import load_cell
    from sdar_task_planner.grasp_constraints import GraspRoom

    # The grasp-room model of the cell, as the full planner uses it.
    room = GraspRoom(load_cell(cell_file))
    options = TaskPlannerOptions(margin=limits.clearance, grasp_room=room)
    result = plan_task_only(instance, limits, options=options, rng=np.random.default_rng(seed))
    b = result.bounds
    metrics = {
        "actions": result.actions,
        "action_lower_bound": b.action_lower_bound,
        "single_arm_actions": b.single_arm_actions,
        "single_arm_actions_exact": b.mfvs_exact,
        "buffer_actions": result.buffer_moves,
        "steps": len(result.steps),
        "step_lower_bound": b.step_lower_bound,
        "plan_time_s": round(result.plan_time_s, 6),
        "modes": {},
    }
    doc = plan_document(
        instance_name=instance.name,
        success=result.success,
        status=result.status,
        message=result.message,
        cell=cell_summary(load_cell_yaml(cell_file)),
        joint_names=joint_names(load_cell_yaml(cell_file)),
        metrics=metrics,
        steps=result.steps,
    )
    return doc, result.success


def _check_out(path: Path) -> None:
    """Refuse an output path that cannot be written before any work is done."""
    if (reason := check_writable(path)) is not None:
        raise CliError(f"--out {path}: {reason}")


def cmd_plan(args: argparse.Namespace) -> int:
    """``sdar plan``: plan an instance and write a ``sdar-plan/1`` file."""
    limits = load_limits(args.cell)
    _check_out(args.out)
    instance = load_instance(args.instance, limits)
    if not args.task_only:
        return _plan_full(args, instance)
    doc, ok = task_only_document(instance, limits, Path(args.cell), args.seed)
    write_plan(doc, args.out, compact=args.compact)
    if args.figures:
        from sdar_description.cell import load_cell

        figures.write_plan_figures(doc, instance, args.figures, cell=load_cell(args.cell))
    m = doc["metrics"]
    for step in doc["steps"]:
        moves = ", ".join(
            f"{mv['arm']}:{mv['object']}{'→buffer' if mv['buffer'] else ''}" for mv in step["moves"]
        )
        print(f"step {step['index']:3d} [{step['kind']}] {moves}")
    print(
        f"{doc['status']}: {m['actions']} actions (lower bound {m['action_lower_bound']}, "
        f"single-arm optimum {m['single_arm_actions']}), {m['steps']} steps "
        f"(lower bound {m['step_lower_bound']}); wrote {args.out}"
    )
    if not ok:
        raise CliError(doc["message"])
    return 0


def _plan_full(args: argparse.Namespace, instance) -> int:
    from sdar_description.cell import load_cell

    from .sdar_m import MotionOptions
    from .tamp import plan_instance

    cell = load_cell(args.cell)

    def progress(step) -> None:
        moves = ", ".join(
            f"{m.arm}:{m.object_id}{'→buffer' if m.to_buffer else ''}" for m in step.moves
        )
        print(
            f"step {step.index:3d} [{step.kind}, {step.mode}] {moves}  "
            f"plan {step.plan_time_s:.3f} s, motion {step.extra['trajectory']['t'][-1]:.2f} s",
            flush=True,
        )

    result = plan_instance(
        instance,
        cell,
        seed=args.seed,
        progress=progress,
        motion_options=MotionOptions(allow_fallbacks=not args.no_fallbacks),
    )
    doc = result.document(instance, cell)
    timed = ""
    if args.asynchronous and result.success:
        from .async_schedule import make_asynchronous

        doc = make_asynchronous(json.loads(json.dumps(doc)), instance, cell)
        tl = doc["timelines"]
        timed = (
            f"; asynchronous: {tl['synchronous_steps']} steps as {tl['blocks']} blocks, makespan "
            f"{doc['metrics']['makespan_s']:.1f} s (synchronous "
            f"{doc['metrics']['synchronous_makespan_s']:.1f} s), scheduled in "
            f"{tl['schedule_time_s']:.2f} s"
        )
    write_plan(doc, args.out, compact=args.compact)
    if args.figures:
        figures.write_plan_figures(doc, instance, args.figures, cell=cell)
    m = result.metrics
    if not result.success:
        raise CliError(f"{result.status}: {result.message} (partial plan in {args.out})")
    print(
        f"SUCCEEDED: {m['steps']} steps (lower bound {m['step_lower_bound']}), "
        f"{m['actions']} actions, makespan {m['makespan_s']:.1f} s, planning "
        f"{m['plan_time_s']:.2f} s (IK {m['ik_time_s']:.2f} s); modes {m['modes']}{timed}; "
        f"wrote {args.out}"
    )
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    """``sdar validate``: replay a plan against its instance; exit 0 only when it holds."""
    from sdar_description.cell import load_cell
    from sdar_task_planner.plan_format import read_plan

    from .validate import PlanViolation, validate_plan

    cell = load_cell(args.cell)
    instance = load_instance(args.instance, cell.tabletop)
    plan = read_plan(args.plan)
    try:
        validate_plan(instance, plan, cell)
    except PlanViolation as err:
        raise CliError(f"invalid plan: {err}") from None
    except (KeyError, TypeError, IndexError, ValueError) as err:
        # A plan that passes the schema but whose content does not fit (ragged
        # trajectories, an object the instance lacks, ...).
        raise CliError(f"invalid plan {args.plan}: malformed content ({err!r})") from None
    steps = len(plan["steps"])
    print(f"valid: {steps} steps, every object at its goal, collision-free, within limits")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``sdar``."""
    parser = argparse.ArgumentParser(prog="sdar", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--cell", type=Path, default=None, help="cell description (default: config/cell.yaml)"
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)

    gen = sub.add_parser("generate", help="generate an instance")
    gen.add_argument("--category", required=True, type=str.upper, choices=CATEGORIES)
    gen.add_argument("--objects", required=True, type=int)
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument(
        "--density", type=float, default=0.7, help="fraction of grid slots in use, (0, 1]"
    )
    gen.add_argument(
        "--packed",
        action="store_true",
        help="slots in one block at the table's centre (with --density 1: as tight as they go)",
    )
    gen.add_argument(
        "--cylinders", type=float, default=0.3, help="fraction of cylinders (shape mix)"
    )
    gen.add_argument(
        "--no-boxed-in",
        action="store_true",
        help="redraw tables on which an object needs a neighbour moved before it can be grasped",
    )
    gen.add_argument("--out", required=True, type=Path)
    gen.set_defaults(func=cmd_generate)

    plan = sub.add_parser("plan", help="plan an instance, write sdar-plan/1 JSON")
    plan.add_argument("instance", type=Path)
    plan.add_argument("--out", required=True, type=Path)
    plan.add_argument("--task-only", action="store_true", help="SDAR-T alone (no trajectories)")
    plan.add_argument("--seed", type=int, default=0, help="seed for buffer/grasp sampling")
    plan.add_argument(
        "--no-fallbacks",
        action="store_true",
        help="synchronous motion only (no ARMUNTANGLE, no sequential mode)",
    )
    plan.add_argument(
        "--async",
        dest="asynchronous",
        action="store_true",
        help="per-arm timelines (sdar-timelines/1): each arm starts its next move as early "
        "as the objects, the other arm and a late gripper allow",
    )
    plan.add_argument(
        "--compact",
        action="store_true",
        help="trajectories in the compact encoding (sdar-compact/1, exactly restored on reading)",
    )
    figures.add_plan_option(plan)
    plan.set_defaults(func=cmd_plan)

    val = sub.add_parser("validate", help="replay and check a sdar-plan/1 file")
    val.add_argument("instance", type=Path)
    val.add_argument("plan", type=Path)
    val.set_defaults(func=cmd_validate)

    bench = sub.add_parser("bench", help="benchmarks")
    bench.add_argument(
        "--micro",
        action="store_true",
        help="IK and collision throughput (ik_queries_per_s, collision_checks_per_s)",
    )
    bench.add_argument(
        "--task",
        action="store_true",
        help="SDAR-T symbolic benchmark (actions, steps, per-step time)",
    )
    bench.add_argument(
        "--motion",
        action="store_true",
        help="SDAR-M on R/S/D/M x 6-16 objects, every plan validated (success, step times)",
    )
    bench.add_argument(
        "--suite",
        choices=SUITES,
        help="the paper's study: SDAR, SDAR-T + plain MP, baseline TP + plain MP, "
        "baseline TP + SDAR-M; writes results.json, report.md and plots to --out",
    )
    bench.add_argument(
        "--instances",
        nargs="+",
        metavar="PATH",
        help="like --suite, on your own instance files (sdar-instance/1) or directories "
        "of them; each case is named after its file",
    )
    bench.add_argument(
        "--out", type=Path, default=Path("out/bench"), help="--suite/--instances output"
    )
    bench.add_argument(
        "--methods",
        default=None,
        help="--suite: comma-separated methods to run (default: the paper's four; also sdar_async)",
    )
    bench.add_argument(
        "--workers", type=int, default=None, help="parallel processes (default: all cores)"
    )
    bench.add_argument("--json", action="store_true", help="print JSON")
    bench.add_argument("--seeds", type=int, default=10)
    bench.set_defaults(func=_cmd_bench)
    plan_recording.add_subcommand(sub)  # sdar record-plan
    viewer.add_subcommand(sub)  # sdar view
    figures.add_subcommand(sub)  # sdar figures
    add_compact_subcommand(sub)  # sdar compact-plan
    return parser


def _cmd_bench(args: argparse.Namespace) -> int:
    from .bench import run_bench

    return run_bench(args)


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        if args.cell is None:
            args.cell = default_cell_file()
        return int(args.func(args))
    except (CliError, ValueError, OSError) as err:
        print(f"sdar {args.command}: error: {_one_line(err)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"sdar {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # no traceback to the user; -v shows it
        if args.verbose:
            raise
        print(
            f"sdar {args.command}: internal error: {_one_line(err)!s} "
            f"({type(err).__name__}; run with -v for the traceback)",
            file=sys.stderr,
        )
        return 3


def _one_line(err: BaseException) -> str:
    if isinstance(err, OSError) and err.filename is not None:
        return f"{err.filename}: {err.strerror or err}"
    return " ".join(str(err).split())


if __name__ == "__main__":
    sys.exit(main())
