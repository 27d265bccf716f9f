"""MCAP recordings of SDAR runs (ROS-free): what Foxglove opens and ``ros2 bag`` would write.

A recording has the topics of a live run — ``/robot_description``, ``/tf_static``, ``/tf``,
``/joint_states``, both arms' trajectories as sent to the drivers, ``/sdar/objects``,
``/sdar/markers`` and the Rearrange feedback — each with its ROS 2 message definition
(``ros2msg`` schema, CDR messages, profile ``ros2``). :class:`Recording` writes either raw CDR
(the live recorder: bytes as they came off DDS) or plain dicts (``sdar record-plan``, which
needs no ROS install: :mod:`plan_recording`, with the dicts of :mod:`recording_messages`);
:func:`summarize` reads one back (message counts and time range).

Message definitions are read from the ``share/<package>/msg`` directories of the ROS
install (``AMENT_PREFIX_PATH``, the venv's wheels) and, for this workspace's own
interfaces, from the source tree.
"""

from __future__ import annotations

import math
import os
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.writer import Writer as Ros2Writer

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
