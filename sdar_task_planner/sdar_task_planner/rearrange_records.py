"""Plan-file records built from PlanMotion responses (used by the Rearrange action)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Pose2D
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from sdar_interfaces.msg import ArmMotion, DualArmMotion, GripperEvent

from .arrangement import Pose2
from .plan_format import Move, PlanStep

_MODE_NAMES = {
    DualArmMotion.SYNCHRONOUS: "synchronous",
    DualArmMotion.UNTANGLED: "untangled",
    DualArmMotion.SEQUENTIAL: "sequential",
    DualArmMotion.ASYNCHRONOUS: "asynchronous",
}
_KIND_NAMES = ("single", "independent", "chain", "swap", "cycle", "place")


def seconds(duration) -> float:
    """A builtin_interfaces Duration [s]."""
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
            "t": [round(seconds(p.time_from_start), 6) for p in points],
            "q": [list(p.positions) for p in points],
            "qd": [list(p.velocities) for p in points],
            "qdd": [list(p.accelerations) for p in points],
        },
        "gripper_events": [
            {
                "t": round(seconds(e.time_from_start), 6),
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
        kind="async"
        if motion.mode == DualArmMotion.ASYNCHRONOUS
        else _KIND_NAMES[motion.sub_task.kind],
        extra=extra,
    )


def _duration(t: float) -> Duration:
    ns = round(t * 1e9)
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def motion_from_step(step: Mapping[str, Any], joint_names: Sequence[str]) -> DualArmMotion:
    """A DualArmMotion from a ``sdar-plan/1`` step with a trajectory.

    The reverse of :func:`step_from_motion`; a step with several moves per arm (an
    asynchronous block) leaves ``left``/``right`` without a move.
    """
    modes = {name: code for code, name in _MODE_NAMES.items()}
    msg = DualArmMotion(mode=modes.get(str(step.get("mode")), DualArmMotion.SYNCHRONOUS))
    traj = step["trajectory"]
    msg.trajectory = JointTrajectory(joint_names=list(joint_names))
    qdd = traj.get("qdd") or [[] for _ in traj["t"]]
    for t, q, qd, a in zip(traj["t"], traj["q"], traj["qd"], qdd, strict=True):
        msg.trajectory.points.append(
            JointTrajectoryPoint(
                positions=[float(v) for v in q],
                velocities=[float(v) for v in qd],
                accelerations=[float(v) for v in a],
                time_from_start=_duration(float(t)),
            )
        )
    for e in step.get("gripper_events", []):
        msg.gripper_events.append(
            GripperEvent(
                time_from_start=_duration(float(e["t"])),
                arm=e["arm"],
                action=GripperEvent.CLOSE if e["action"] == "close" else GripperEvent.OPEN,
                object_id=int(e["object"]),
                opening=float(e.get("opening", 0.0)),
            )
        )
    moves = list(step.get("moves", []))
    for arm in ("left", "right"):
        mine = [m for m in moves if m["arm"] == arm]
        motion = ArmMotion(object_id=-1)
        if len(mine) == 1:
            m = mine[0]
            motion = ArmMotion(
                object_id=int(m["object"]),
                from_pose=Pose2D(x=m["from"][0], y=m["from"][1], theta=m["from"][2]),
                to_pose=Pose2D(x=m["to"][0], y=m["to"][1], theta=m["to"][2]),
                to_buffer=bool(m.get("buffer", False)),
            )
        setattr(msg, arm, motion)
    return msg
