"""Plan-file records built from PlanMotion responses (used by the Rearrange action)."""

from __future__ import annotations

from typing import Any

from sdar_interfaces.msg import DualArmMotion, GripperEvent

from .arrangement import Pose2
from .plan_format import Move, PlanStep

_MODE_NAMES = {
    DualArmMotion.SYNCHRONOUS: "synchronous",
    DualArmMotion.UNTANGLED: "untangled",
    DualArmMotion.SEQUENTIAL: "sequential",
}
_KIND_NAMES = ("single", "independent", "chain", "swap", "cycle", "place")


def _seconds(duration) -> float:
    return duration.sec + 1e-9 * duration.nanosec


def step_from_motion(index: int, motion: DualArmMotion, plan_time_s: float) -> PlanStep:
    """A ``sdar-plan/1`` step from a planned DualArmMotion."""
    moves = []
    for arm in ("left", "right"):
        m = getattr(motion, arm)
        if m.object_id < 0:
            continue
        moves.append(
            Move(
                arm,
                int(m.object_id),
                Pose2(m.from_pose.x, m.from_pose.y, m.from_pose.theta),
                Pose2(m.to_pose.x, m.to_pose.y, m.to_pose.theta),
                bool(m.to_buffer),
                {
                    "approach_angle": m.grasp.approach_angle,
                    "yaw": m.grasp.yaw,
                    "opening": m.grasp.opening,
                },
            )
        )
    points = motion.trajectory.points
    extra: dict[str, Any] = {
        "trajectory": {
            "t": [round(_seconds(p.time_from_start), 6) for p in points],
            "q": [list(p.positions) for p in points],
            "qd": [list(p.velocities) for p in points],
            "qdd": [list(p.accelerations) for p in points],
        },
        "gripper_events": [
            {
                "t": round(_seconds(e.time_from_start), 6),
                "arm": e.arm,
                "action": "close" if e.action == GripperEvent.CLOSE else "open",
                "object": int(e.object_id),
                "opening": e.opening,
            }
            for e in motion.gripper_events
        ],
    }
    return PlanStep(
        index=index,
        mode=_MODE_NAMES.get(motion.mode, "synchronous"),
        moves=moves,
        plan_time_s=plan_time_s,
        kind=_KIND_NAMES[motion.sub_task.kind],
        extra=extra,
    )
