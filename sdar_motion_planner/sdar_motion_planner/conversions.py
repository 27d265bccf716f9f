"""Conversions between sdar_interfaces messages and the SDAR-M core types."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Pose, Pose2D
from sdar_description.cell import Cell
from sdar_task_planner.arrangement import Pose2
from sdar_task_planner.conversions import order_move_from_msg, sub_task_from_msg, sub_task_to_msg
from sdar_task_planner.order_model import OrderMove
from sdar_task_planner.sdar_t import GripperAction, TaskPlan
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from sdar_interfaces.msg import ArmMotion as ArmMotionMsg
from sdar_interfaces.msg import ArmState as ArmStateMsg
from sdar_interfaces.msg import DualArmMotion
from sdar_interfaces.msg import Grasp as GraspMsg
from sdar_interfaces.msg import GripperEvent as GripperEventMsg
from sdar_interfaces.msg import TaskPlan as TaskPlanMsg

from .sdar_m import ArmOption, Mode, StepResult
from .timing import TimedTrajectory

_MODES = {
    Mode.SYNCHRONOUS: DualArmMotion.SYNCHRONOUS,
    Mode.UNTANGLED: DualArmMotion.UNTANGLED,
    Mode.SEQUENTIAL: DualArmMotion.SEQUENTIAL,
}


def task_plan_from_msg(msg: TaskPlanMsg) -> tuple[TaskPlan, list[OrderMove]]:
    """TaskPlan message → core plan and the searched order's moves.

    The caller rebuilds the order from the table (``sdar_t.order_from_moves``).

    Raises:
        ValueError: ``keeping`` counts more candidates than there are.
    """
    candidates = tuple(sub_task_from_msg(c) for c in msg.candidates)
    if candidates and msg.keeping > len(candidates):  # none: the caller names that first
        raise ValueError(
            f"task_plan.keeping = {msg.keeping} but it has {len(candidates)} candidate(s)"
        )
    plan = TaskPlan(
        candidates=candidates,
        left_gripper=GripperAction(msg.left_gripper_action),
        right_gripper=GripperAction(msg.right_gripper_action),
        need_buffer=bool(msg.need_buffer),
        searched_actions=len(msg.order) if msg.order else None,
        keeping=int(msg.keeping),
    )
    return plan, [order_move_from_msg(m) for m in msg.order]


def joint_positions(msg: JointState, cell: Cell) -> np.ndarray:
    """The 12 arm joint positions [rad] of a JointState, in the cell's order.

    Raises:
        ValueError: a joint is missing, duplicated or not finite, or the arrays disagree.
    """
    if len(msg.position) != len(msg.name):
        raise ValueError(f"joint_state has {len(msg.name)} names but {len(msg.position)} positions")
    if len(set(msg.name)) != len(msg.name):
        raise ValueError("joint_state names a joint twice")
    by_name = dict(zip(msg.name, msg.position, strict=True))
    missing = [n for n in cell.joint_names() if n not in by_name]
    if missing:
        raise ValueError(f"joint_state lacks joint(s) {missing}; got {list(msg.name)}")
    q = np.array([by_name[n] for n in cell.joint_names()], dtype=float)
    for name, v in zip(cell.joint_names(), q, strict=True):
        if not np.isfinite(v):
            raise ValueError(f"joint_state has a non-finite position for {name} ({v})")
    return q


def check_joint_limits(q: np.ndarray, cell: Cell) -> None:
    """Raise ValueError naming the first joint of ``q`` (12,) outside the cell's limits."""
    lo = np.tile(cell.limits.position_min, len(cell.arms))
    hi = np.tile(cell.limits.position_max, len(cell.arms))
    for j, name in enumerate(cell.joint_names()):
        if not lo[j] <= q[j] <= hi[j]:
            raise ValueError(
                f"joint_state: {name} = {q[j]:.4f} rad is outside its limits "
                f"[{lo[j]:.4f}, {hi[j]:.4f}] rad"
            )


def _duration(t: float) -> Duration:
    ns = round(t * 1e9)
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def finger_openings(msg: JointState, cell: Cell) -> dict[str, float]:
    """Finger openings [m] of the grippers the JointState reports (others left out)."""
    by_name = dict(zip(msg.name, msg.position, strict=False))
    out = {}
    for arm, name in zip(cell.arms, cell.gripper_joint_names(), strict=True):
        if name in by_name and math.isfinite(by_name[name]):
            out[arm] = cell.gripper.max_opening - 2.0 * float(by_name[name])
    return out


def trajectory_to_msg(traj: TimedTrajectory, names: list[str]) -> JointTrajectory:
    """TimedTrajectory → JointTrajectory (positions, velocities, accelerations)."""
    msg = JointTrajectory(joint_names=list(names))
    for k in range(len(traj.t)):
        msg.points.append(
            JointTrajectoryPoint(
                positions=traj.q[k].tolist(),
                velocities=traj.qd[k].tolist(),
                accelerations=traj.qdd[k].tolist(),
                time_from_start=_duration(float(traj.t[k])),
            )
        )
    return msg


def _pose2d(p: Pose2) -> Pose2D:
    return Pose2D(x=p.x, y=p.y, theta=p.theta)


def _grasp_msg(option: ArmOption, cell: Cell, objects) -> GraspMsg:
    tcp = option.grasp.tcp_at(objects[option.object_id], option.from_pose)
    w, x, y, z = _quat(tcp[:3, :3])
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in tcp[:3, 3])
    pose.orientation.w, pose.orientation.x, pose.orientation.y, pose.orientation.z = w, x, y, z
    return GraspMsg(
        approach_angle=option.grasp.approach_angle,
        yaw=option.grasp.yaw_at(option.from_pose),
        opening=option.grasp.opening,
        tcp_pose=pose,
    )


def _quat(r: np.ndarray) -> tuple[float, float, float, float]:
    from sdar_description.kinematic_tree import matrix_to_quat

    return matrix_to_quat(r)


def motion_to_msg(result: StepResult, cell: Cell, objects) -> DualArmMotion:
    """StepResult → DualArmMotion message."""
    assert result.trajectory is not None and result.sub_task is not None
    msg = DualArmMotion()
    msg.trajectory = trajectory_to_msg(result.trajectory, cell.joint_names())
    for e in result.gripper_events:
        msg.gripper_events.append(
            GripperEventMsg(
                time_from_start=_duration(e.t),
                arm=e.arm,
                action=GripperEventMsg.CLOSE if e.action == "close" else GripperEventMsg.OPEN,
                object_id=e.object_id,
                opening=e.opening,
            )
        )
    msg.sub_task = sub_task_to_msg(result.sub_task)
    for arm in cell.arms:
        option = result.options.get(arm)
        motion = ArmMotionMsg(object_id=-1)
        if option is not None:
            motion = ArmMotionMsg(
                object_id=option.object_id,
                from_pose=_pose2d(option.from_pose),
                to_pose=_pose2d(option.to_pose),
                to_buffer=option.to_buffer,
                grasp=_grasp_msg(option, cell, objects),
            )
        setattr(msg, arm, motion)
    msg.mode = _MODES[result.mode]
    return msg


def arm_state_after(arm: str) -> ArmStateMsg:
    """Both arms end a step TO_START with the gripper open and nothing assigned."""
    return ArmStateMsg(
        arm=arm,
        stage=ArmStateMsg.TO_START,
        gripper=ArmStateMsg.GRIPPER_OPEN,
        object_id=ArmStateMsg.NO_OBJECT,
    )


def arrangement_after(current: Mapping[int, Pose2], result: StepResult) -> dict[int, Pose2]:
    """The arrangement once the step's objects are placed."""
    out = dict(current)
    for option in result.options.values():
        out[option.object_id] = option.to_pose
    return out
