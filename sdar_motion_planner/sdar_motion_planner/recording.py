"""MCAP recordings of SDAR runs (ROS-free): what Foxglove opens and ``ros2 bag`` would write.

A recording has the topics of a live run — ``/robot_description``, ``/tf_static``, ``/tf``,
``/joint_states``, both arms' trajectories as sent to the drivers, ``/sdar/objects``,
``/sdar/markers`` and the Rearrange feedback — each with its ROS 2 message definition
(``ros2msg`` schema, CDR messages, profile ``ros2``). :class:`Recording` writes either raw CDR
(the live recorder: bytes as they came off DDS) or plain dicts (``sdar record-plan``, which
needs no ROS install). :func:`record_plan` turns an offline plan into the recording a live
run of it would leave; :func:`summarize` reads one back (message counts and time range).

Message definitions are read from the ``share/<package>/msg`` directories of the ROS
install (``AMENT_PREFIX_PATH``, the venv's wheels) and, for this workspace's own
interfaces, from the source tree.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.writer import Writer as Ros2Writer
from sdar_description.cell import Cell
from sdar_description.kinematic_tree import matrix_to_quat
from sdar_task_planner.arrangement import Instance, ObjectSpec, Pose2, Shape

from .markers import MarkerSpec, SceneState, scene_markers
from .plan_playback import PlanPlayback, PlaybackState

# Topic → message type of a recording (live and offline alike).
TRAJECTORY_TOPIC = "/{arm}_scaled_joint_trajectory_controller/joint_trajectory"
FEEDBACK_TOPIC = "/sdar/rearrange/_action/feedback"
FEEDBACK_TYPE = "sdar_interfaces/action/Rearrange_FeedbackMessage"
TOPICS: dict[str, str] = {
    "/robot_description": "std_msgs/msg/String",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/joint_states": "sensor_msgs/msg/JointState",
    TRAJECTORY_TOPIC.format(arm="left"): "trajectory_msgs/msg/JointTrajectory",
    TRAJECTORY_TOPIC.format(arm="right"): "trajectory_msgs/msg/JointTrajectory",
    "/sdar/objects": "sdar_interfaces/msg/Arrangement",
    "/sdar/markers": "visualization_msgs/msg/MarkerArray",
    FEEDBACK_TOPIC: FEEDBACK_TYPE,
}
LATCHED_TOPICS = frozenset({"/robot_description", "/tf_static"})
# Rates [Hz of plan time] of `sdar record-plan`.
STATE_RATE = 30.0
OBJECTS_RATE = 10.0
MARKER_RATE = 5.0

_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 "
    "string wstring".split()
)
_SEPARATOR = "=" * 80
_REPO = Path(__file__).resolve().parents[2]
_SOURCE_INTERFACES = {
    "sdar_interfaces": _REPO / "sdar_interfaces",
    "tf2_msgs": _REPO / "third_party" / "tf2_msgs",
}


# -- message definitions ------------------------------------------------------------------
def _share_dirs(package: str) -> list[Path]:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    dirs = [Path(p) / "share" / package for p in prefixes]
    dirs.append(Path(sys.prefix) / "share" / package)
    if package in _SOURCE_INTERFACES:
        dirs.append(_SOURCE_INTERFACES[package])
    return dirs


def _interface_text(package: str, kind: str, name: str) -> str:
    for d in _share_dirs(package):
        path = d / kind / f"{name}.{'action' if kind == 'action' else 'msg'}"
        if path.is_file():
            return path.read_text()
    raise FileNotFoundError(
        f"no definition of {package}/{kind}/{name} in {[str(d) for d in _share_dirs(package)]}: "
        "source install/local_setup.bash"
    )


def _split_type(name: str) -> tuple[str, str]:
    parts = name.split("/")
    if len(parts) == 3:
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f"message type must be 'package/msg/Type', got {name!r}")


def _qualify(text: str, package: str) -> tuple[str, list[str]]:
    """Definition text with every field type fully qualified, and the types it uses."""
    lines, used = [], []
    for line in text.splitlines():
        body = line.split("#", 1)[0].strip()
        if not body:
            lines.append(line)
            continue
        ftype, rest = body.split(None, 1) if " " in body else (body, "")
        base = re.split(r"[\[<]", ftype, maxsplit=1)[0]
        suffix = ftype[len(base) :]
        if base in _PRIMITIVES:
            lines.append(body)
            continue
        if base == "Header":
            base = "std_msgs/Header"
        elif "/" not in base:
            base = f"{package}/{base}"
        used.append(base)
        lines.append(f"{base}{suffix} {rest}")
    return "\n".join(lines).strip() + "\n", used


def message_definition(type_name: str) -> str:
    """The ``ros2msg`` definition of a message type with all its dependencies (MCAP schema).

    ``type_name`` is ``package/msg/Type``; the Rearrange feedback topic's type
    ``sdar_interfaces/action/Rearrange_FeedbackMessage`` is built from the action file.
    """
    done: dict[str, str] = {}
    order: list[str] = []

    def text_of(name: str) -> str:
        package, short = _split_type(name)
        if name == FEEDBACK_TYPE:
            return (
                "unique_identifier_msgs/UUID goal_id\nsdar_interfaces/Rearrange_Feedback feedback\n"
            )
        if short.endswith("_Feedback") and package == "sdar_interfaces":
            action = _interface_text(package, "action", short[: -len("_Feedback")])
            return action.split("\n---", 2)[2].lstrip("-\n")
        return _interface_text(package, "msg", short)

    def visit(name: str) -> None:
        package, short = _split_type(name)
        key = f"{package}/{short}"
        if key in done:
            return
        done[key] = ""
        text, used = _qualify(text_of(name), package)
        done[key] = text
        order.append(key)
        for dep in used:
            visit(dep)

    visit(type_name)
    root, *deps = order
    parts = [done[root]]
    for key in deps:
        parts.append(f"{_SEPARATOR}\nMSG: {key}\n{done[key]}")
    return "\n".join(parts)


# -- writing -------------------------------------------------------------------------------
class Recording:
    """An MCAP file being written (context manager; :meth:`close` finishes it).

    Args:
        path: the ``.mcap`` file (parent directories are created).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._writer = Ros2Writer(self._file)
        self._schemas: dict[str, Any] = {}
        self._encoders: dict[str, Any] = {}
        self._channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _schema(self, type_name: str):
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_msgdef(
                type_name.replace("/msg/", "/"), message_definition(type_name)
            )
        return self._schemas[type_name]

    def write(self, topic: str, type_name: str, message: Mapping[str, Any], t_ns: int) -> None:
        """Write a message given as nested dicts (fields by name; missing = default)."""
        if type_name not in self._encoders:
            # mcap_ros2's parser refuses '_' in type names (Rearrange_FeedbackMessage): encode
            # with a renamed copy of the definition; the CDR layout is the same.
            name = type_name.replace("/msg/", "/").replace("_Feedback", "Feedback")
            text = message_definition(type_name).replace("_Feedback", "Feedback")
            self._encoders[type_name] = serialize_dynamic(name, text)[name]
        self.write_cdr(topic, type_name, self._encoders[type_name](message), t_ns)

    def write_cdr(self, topic: str, type_name: str, data: bytes, t_ns: int) -> None:
        """Write a message already serialized as CDR (as received from DDS)."""
        if topic not in self._channels:
            schema = self._schema(type_name)
            self._channels[topic] = self._writer._writer.register_channel(topic, "cdr", schema.id)
        self._writer._writer.add_message(self._channels[topic], t_ns, data, t_ns)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self) -> None:
        """Finish the file (summary, statistics); further writes fail."""
        if not self._file.closed:
            self._writer.finish()
            self._file.close()


@dataclass(frozen=True, slots=True)
class RecordingSummary:
    """Messages per topic and the time range [ns] of a recording."""

    counts: Mapping[str, int]
    start_ns: int
    end_ns: int

    @property
    def duration_s(self) -> float:
        """Time from the first to the last message [s]."""
        return (self.end_ns - self.start_ns) * 1e-9

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form (for summary.json)."""
        return {
            "topics": dict(sorted(self.counts.items())),
            "messages": sum(self.counts.values()),
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "duration_s": round(self.duration_s, 3),
        }


def summarize(path: str | Path) -> RecordingSummary:
    """Read an MCAP file back: messages per topic and the time range of its messages."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is not None and summary.statistics is not None:
            stats = summary.statistics
            counts = {
                summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()
            }
            return RecordingSummary(counts, stats.message_start_time, stats.message_end_time)
        counts: dict[str, int] = {}
        start, end = math.inf, -math.inf
        for _, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            start, end = min(start, message.log_time), max(end, message.log_time)
        return RecordingSummary(counts, int(start if counts else 0), int(end if counts else 0))


# -- dict messages -------------------------------------------------------------------------
def _stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}


def _header(t_ns: int, frame: str = "") -> dict[str, Any]:
    return {"stamp": _stamp(t_ns), "frame_id": frame}


def tf_message(transforms, t_ns: int) -> dict[str, Any]:
    """``tf2_msgs/TFMessage`` of :class:`cell_state.FrameTransform` s."""
    out = []
    for t in transforms:
        w, x, y, z = matrix_to_quat(t.matrix[:3, :3])
        p = t.matrix[:3, 3]
        out.append(
            {
                "header": _header(t_ns, t.parent),
                "child_frame_id": t.child,
                "transform": {
                    "translation": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
                    "rotation": {"x": x, "y": y, "z": z, "w": w},
                },
            }
        )
    return {"transforms": out}


def arrangement_message(
    objects: Mapping[int, ObjectSpec], poses: Mapping[int, Pose2], t_ns: int
) -> dict[str, Any]:
    """``sdar_interfaces/Arrangement`` of objects at poses."""
    out = []
    for oid in sorted(poses):
        spec, p = objects[oid], poses[oid]
        out.append(
            {
                "id": oid,
                "shape": 1 if spec.shape is Shape.CYLINDER else 0,
                "size": [float(v) for v in spec.size],
                "pose": {"x": p.x, "y": p.y, "theta": p.theta},
            }
        )
    return {"header": _header(t_ns, "table"), "objects": out}


def marker_array_message(specs: Iterable[MarkerSpec], t_ns: int) -> dict[str, Any]:
    """``visualization_msgs/MarkerArray``: DELETEALL, then every spec (as marker_conversions)."""
    markers = [{"header": _header(t_ns, "table"), "action": 3}]
    for s in specs:
        markers.append(
            {
                "header": _header(t_ns, "table"),
                "ns": s.ns,
                "id": int(s.id),
                "type": int(s.kind),
                "action": 0,
                "pose": {
                    "position": dict(zip("xyz", map(float, s.position), strict=True)),
                    "orientation": {
                        "x": 0.0,
                        "y": 0.0,
                        "z": math.sin(0.5 * s.yaw),
                        "w": math.cos(0.5 * s.yaw),
                    },
                },
                "scale": dict(zip("xyz", map(float, s.scale), strict=True)),
                "color": dict(zip("rgba", map(float, s.colour), strict=True)),
                "points": [{"x": p[0], "y": p[1], "z": p[2]} for p in s.points],
                "text": s.text,
                "frame_locked": True,
            }
        )
    return {"markers": markers}


_SUB_TASK_KINDS = {"single": 0, "independent": 1, "chain": 2, "swap": 3, "cycle": 4, "place": 5}


def feedback_message(step: Mapping[str, Any], objects_remaining: int) -> dict[str, Any]:
    """The Rearrange feedback of a step being executed (phase EXECUTING)."""
    tasks = {"left": {"action": 1, "object_id": -1}, "right": {"action": 1, "object_id": -1}}
    for m in step.get("moves", []):
        tasks[m["arm"]] = {
            "action": 0,
            "object_id": int(m["object"]),
            "to_buffer": bool(m.get("buffer", False)),
        }
    return {
        "goal_id": {"uuid": [0] * 16},
        "feedback": {
            "step_index": int(step["index"]),
            "phase": 3,
            "current_sub_task": {
                "kind": _SUB_TASK_KINDS.get(str(step.get("kind", "")), 1),
                **tasks,
            },
            "objects_remaining": objects_remaining,
            "message": f"step {step['index']}: {step.get('mode', '')}",
        },
    }


def joint_state_message(cell: Cell, state: PlaybackState, t_ns: int) -> dict[str, Any]:
    """``sensor_msgs/JointState`` as the drivers publish it: 12 arm joints + 2 fingers [m]."""
    names = [*cell.joint_names(), *cell.gripper_joint_names()]
    position = [*map(float, state.q), *(state.finger_travel[a] for a in cell.arms)]
    return {"header": _header(t_ns), "name": names, "position": position}


def trajectory_messages(
    cell: Cell, step: Mapping[str, Any], t_ns: int
) -> dict[str, dict[str, Any]]:
    """Arm → the ``JointTrajectory`` the shim would send for a whole step (stamp = start)."""
    traj = step["trajectory"]
    out = {}
    for k, arm in enumerate(cell.arms):
        cols = slice(6 * k, 6 * k + 6)
        points = []
        for i, t in enumerate(traj["t"]):
            ns = round(float(t) * 1e9)
            point = {
                "positions": list(map(float, traj["q"][i][cols])),
                "time_from_start": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000},
            }
            if "qd" in traj:
                point["velocities"] = list(map(float, traj["qd"][i][cols]))
            if "qdd" in traj:
                point["accelerations"] = list(map(float, traj["qdd"][i][cols]))
            points.append(point)
        out[arm] = {"header": _header(t_ns), "joint_names": cell.joint_names(arm), "points": points}
    return out


# -- sdar record-plan ----------------------------------------------------------------------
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
