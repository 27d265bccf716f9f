"""``sdar record-plan``: an offline plan as the MCAP recording a live run of it would leave.

:func:`record_plan` replays the plan (:class:`plan_playback.PlanPlayback`) and writes every
topic of :data:`recording.TOPICS` at the rates below, built by :mod:`recording_messages`;
:func:`add_subcommand` registers the command line.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sdar_description.cell import Cell
from sdar_task_planner.arrangement import Instance

from .markers import MarkerSpec, SceneState, scene_markers
from .plan_playback import PlanPlayback, PlaybackState
from .recording import (
    FEEDBACK_TOPIC,
    TOPICS,
    TRAJECTORY_TOPIC,
    Recording,
    RecordingSummary,
    summarize,
)
from .recording_messages import (
    arrangement_message,
    feedback_message,
    joint_state_message,
    marker_array_message,
    tf_message,
    trajectory_messages,
)

# Rates [Hz of plan time] of `sdar record-plan`.
STATE_RATE = 30.0
OBJECTS_RATE = 10.0
MARKER_RATE = 5.0


# -- replay into a recording --------------------------------------------------------------
def playback_markers(playback: PlanPlayback, state: PlaybackState) -> list[MarkerSpec]:
    """The markers of a plan at one instant (as the live marker publisher draws them)."""
    index = state.step
    return scene_markers(
        SceneState(
            objects=playback.instance.objects,
            poses=state.poses,
            goal=playback.instance.goal,
            held=state.held,
            buffers=playback.buffers_until(index),
            tcp_paths=playback.step_tcp_paths(index),
            margin=playback.cell.tabletop.clearance,
            grasp_room=playback.grasp_room,
        )
    )


def record_plan(
    plan: Mapping[str, Any],
    instance: Instance,
    cell: Cell,
    path: str | Path,
    *,
    start_ns: int | None = None,
    state_rate: float = STATE_RATE,
    objects_rate: float = OBJECTS_RATE,
    marker_rate: float = MARKER_RATE,
    mesh_uri: str | None = None,
) -> RecordingSummary:
    """Write the recording a live run of ``plan`` would leave.

    Args:
        plan: a ``sdar-plan/1`` document with trajectories.
        instance: its instance.
        cell: the cell.
        path: the ``.mcap`` file.
        start_ns: log time [ns since the epoch] of the plan's t = 0 (default: now).
        state_rate, objects_rate, marker_rate: [Hz of plan time] of ``/tf`` and
            ``/joint_states``, of ``/sdar/objects``, of ``/sdar/markers``.
        mesh_uri: prefix of the mesh files in ``/robot_description``; default
            ``package://sdar_description/meshes/`` (a ``file://`` directory lets Foxglove
            load them without a ROS package path).
    """
    # Imported here: the `sdar` command line registers this module for every command.
    from sdar_description.cell_state import CellState
    from sdar_description.urdf import cell_urdf

    playback = PlanPlayback(plan, instance, cell)
    cs = CellState(cell)
    t0 = time.time_ns() if start_ns is None else int(start_ns)

    def ns(t: float) -> int:
        return t0 + round(t * 1e9)

    # Every event in time order (MCAP readers prefer it), then written.
    events: list[tuple[int, int, str, Any]] = []
    seq = 0

    def add(t: float, topic: str, payload: Any) -> None:
        nonlocal seq
        events.append((ns(t), seq, topic, payload))
        seq += 1

    urdf = cell_urdf(cell) if mesh_uri is None else cell_urdf(cell, mesh_uri=mesh_uri)
    add(0.0, "/robot_description", {"data": urdf})
    add(0.0, "/tf_static", ("static", None))
    n = math.floor(playback.duration * state_rate) + 1
    for k in range(n):
        add(k / state_rate, "/joint_states", ("state", k / state_rate))
    for k in range(math.floor(playback.duration * objects_rate) + 1):
        add(k / objects_rate, "/sdar/objects", ("objects", k / objects_rate))
    for k in range(math.floor(playback.duration * marker_rate) + 1):
        add(k / marker_rate, "/sdar/markers", ("markers", k / marker_rate))
    remaining = len(instance.goal)
    for info, step in zip(playback.steps, plan["steps"], strict=True):
        add(info.start, FEEDBACK_TOPIC, feedback_message(step, remaining))
        remaining -= sum(1 for m in step.get("moves", []) if not m.get("buffer"))
        for arm, msg in trajectory_messages(cell, step, ns(info.start)).items():
            add(info.start, TRAJECTORY_TOPIC.format(arm=arm), msg)
    events.sort(key=lambda e: (e[0], e[1]))
    with Recording(path) as rec:
        for t_ns, _, topic, payload in events:
            type_name = TOPICS[topic]
            if isinstance(payload, tuple):
                what, t = payload
                if what == "static":
                    rec.write(
                        "/tf_static", type_name, tf_message(cs.static_transforms(), t_ns), t_ns
                    )
                    continue
                state = playback.state_at(t)
                if what == "state":
                    js = joint_state_message(cell, state, t_ns)
                    rec.write("/joint_states", type_name, js, t_ns)
                    positions = dict(zip(js["name"], js["position"], strict=True))
                    tf = tf_message(cs.moving_transforms(positions), t_ns)
                    rec.write("/tf", TOPICS["/tf"], tf, t_ns)
                elif what == "objects":
                    msg = arrangement_message(instance.objects, state.planar_poses(), t_ns)
                    rec.write(topic, type_name, msg, t_ns)
                else:
                    msg = marker_array_message(playback_markers(playback, state), t_ns)
                    rec.write(topic, type_name, msg, t_ns)
            else:
                rec.write(topic, type_name, payload, t_ns)
    return summarize(path)


# -- command line --------------------------------------------------------------------------
def add_subcommand(subparsers) -> argparse.ArgumentParser:
    """Register ``sdar record-plan PLAN.json INSTANCE --out run.mcap`` (handler in ``func``)."""
    p = subparsers.add_parser(
        "record-plan",
        help="turn an offline plan into an MCAP recording (Foxglove)",
        description="Write the MCAP recording a live run of PLAN would leave: "
        "/robot_description, /tf_static, /tf, /joint_states, both trajectories, "
        "/sdar/objects, /sdar/markers and the Rearrange feedback.",
    )
    p.add_argument("plan", type=Path, help="sdar-plan/1 file with trajectories")
    p.add_argument("instance", type=Path, help="the sdar-instance/1 file it was planned for")
    p.add_argument("--out", required=True, type=Path, help="the .mcap file to write")
    p.add_argument("--rate", type=float, default=STATE_RATE, help="/tf and /joint_states rate [Hz]")
    p.add_argument(
        "--file-meshes",
        action="store_true",
        help="mesh paths in /robot_description as file:// URIs of this machine (Foxglove "
        "loads them without a ROS package path)",
    )
    p.set_defaults(func=record_plan_command)
    return p


def load_inputs(plan_path: str | Path, instance_path: str | Path, cell_path=None):
    """(plan, instance, cell) of command-line arguments; ValueError with one line."""
    from sdar_description.cell import load_cell
    from sdar_description.config_paths import default_cell_file
    from sdar_task_planner.compact_trajectory import expand_document
    from sdar_task_planner.instance_io import load_instance

    try:
        plan = expand_document(json.loads(Path(plan_path).read_text()))
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"{plan_path}: cannot read the plan ({err})") from None
    if not isinstance(plan, dict) or plan.get("format") != "sdar-plan/1":
        raise ValueError(f"{plan_path}: not a sdar-plan/1 file")
    cell = load_cell(Path(cell_path) if cell_path else default_cell_file())
    instance = load_instance(instance_path, cell.tabletop)
    return plan, instance, cell


def record_plan_command(args: argparse.Namespace) -> int:
    """``sdar record-plan``: one summary line; ValueError (one line) on bad input."""
    if not args.rate > 0:
        raise ValueError(f"--rate must be positive, got {args.rate}")
    plan, instance, cell = load_inputs(args.plan, args.instance, getattr(args, "cell", None))
    mesh_uri = None
    if args.file_meshes:
        mesh_uri = f"file://{Path(cell.mesh_dir or '').resolve()}/"
    summary = record_plan(plan, instance, cell, args.out, state_rate=args.rate, mesh_uri=mesh_uri)
    print(
        f"wrote {args.out}: {sum(summary.counts.values())} messages on "
        f"{len(summary.counts)} topics, {summary.duration_s:.1f} s"
    )
    return 0
