"""The ``sdar-plan/1`` file: steps with object moves (and, from SDAR-M, trajectories)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .arrangement import Pose2
from .atomic_io import write_text_atomic
from .compact_trajectory import compact_document, expand_document
from .file_schemas import check_document, read_text_input

PLAN_FORMAT = "sdar-plan/1"
# The versioned extension for asynchronous plans: the document's ``timelines`` header
# names it, and each of its steps of mode ASYNC_MODE is a block in which the two arms
# follow their own timelines on one clock (a gripper acts with its own arm at rest, the
# other arm may move; see README "Asynchronous plans").
TIMELINES_FORMAT = "sdar-timelines/1"
ASYNC_MODE = "asynchronous"


@dataclass(frozen=True, slots=True)
class Move:
    """One arm moving one object in a step (poses in the `table` frame)."""

    arm: str
    object_id: int
    from_pose: Pose2
    to_pose: Pose2
    to_buffer: bool
    grasp: Mapping[str, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The plan-file mapping of the move."""
        out: dict[str, Any] = {
            "arm": self.arm,
            "object": self.object_id,
            "from": [round(v, 6) for v in self.from_pose.as_list()],
            "to": [round(v, 6) for v in self.to_pose.as_list()],
            "buffer": self.to_buffer,
        }
        if self.grasp is not None:
            out["grasp"] = dict(self.grasp)
        return out

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> Move:
        """Parse a plan-file move."""
        return Move(
            arm=str(data["arm"]),
            object_id=int(data["object"]),
            from_pose=Pose2(*map(float, data["from"])),
            to_pose=Pose2(*map(float, data["to"])),
            to_buffer=bool(data.get("buffer", False)),
            grasp=data.get("grasp"),
        )


@dataclass(slots=True)
class PlanStep:
    """One dual-arm step."""

    index: int
    mode: str
    moves: list[Move]
    plan_time_s: float = 0.0
    kind: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The plan-file mapping of the step; ``extra`` holds trajectory and gripper events."""
        out: dict[str, Any] = {
            "index": self.index,
            "mode": self.mode,
            "kind": self.kind,
            "plan_time_s": round(self.plan_time_s, 6),
            "moves": [m.to_dict() for m in self.moves],
        }
        out.update(self.extra)
        return out


def plan_document(
    *,
    instance_name: str,
    success: bool,
    status: str,
    message: str,
    cell: Mapping[str, Any],
    joint_names: Sequence[str],
    metrics: Mapping[str, Any],
    steps: Sequence[PlanStep],
) -> dict[str, Any]:
    """Assemble a ``sdar-plan/1`` document."""
    return {
        "format": PLAN_FORMAT,
        "instance": instance_name,
        "success": success,
        "status": status,
        "message": message,
        "cell": dict(cell),
        "joint_names": list(joint_names),
        "metrics": dict(metrics),
        "steps": [s.to_dict() for s in steps],
    }


def write_plan(document: Mapping[str, Any], path: str | Path, *, compact: bool = False) -> None:
    """Write a plan document as JSON, atomically (a crash leaves the old file whole).

    Args:
        document: the ``sdar-plan/1`` document.
        path: where to write it.
        compact: trajectories in the compact encoding (``sdar-compact/1``: integers on the
            plan's decimal grid, delta-coded and compressed; :func:`read_plan` restores
            them exactly).

    Raises:
        OSError: the file cannot be written (the message names the path).
    """
    if compact:
        document = compact_document(document)
    text = json.dumps(document, indent=None if compact else 1)
    write_text_atomic(path, text + "\n")


def read_plan(path: str | Path) -> dict[str, Any]:
    """Read a plan document, checked against the ``sdar-plan/1`` schema.

    Compact trajectories (``sdar-compact/1``) are expanded first: the schema and every
    reader see plain ``{t, q, qd, qdd}`` lists.

    Raises:
        ValueError: one line naming the file and the first problem (missing, a
            directory, empty, binary, not JSON, a field missing or of the wrong type).
    """
    path = Path(path)
    text = read_text_input(path, "plan file")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(
            f"{path}: not valid JSON at line {err.lineno}, column {err.colno}: {err.msg}"
        ) from None
    if not isinstance(data, dict) or data.get("format") != PLAN_FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise ValueError(f"{path}: field 'format' must be '{PLAN_FORMAT}', got {found!r}")
    try:
        data = expand_document(data)  # compact trajectories (sdar-compact/1) back to lists
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None
    check_document(data, PLAN_FORMAT, source=str(path))
    return data
