"""Conversions between sdar_interfaces messages and the SDAR-T core types.

Every message the node receives passes through here; malformed content raises
``ValueError`` with a message that names the field and object.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from geometry_msgs.msg import Pose2D

from sdar_interfaces.msg import ArmState as ArmStateMsg
from sdar_interfaces.msg import ArmTask as ArmTaskMsg
from sdar_interfaces.msg import Arrangement as ArrangementMsg
from sdar_interfaces.msg import DependencyGraph as DependencyGraphMsg
from sdar_interfaces.msg import IdGroup
from sdar_interfaces.msg import Object as ObjectMsg
from sdar_interfaces.msg import OrderMove as OrderMoveMsg
from sdar_interfaces.msg import SubTask as SubTaskMsg
from sdar_interfaces.msg import TaskPlan as TaskPlanMsg

from .arrangement import ObjectSpec, Pose2, Shape
from .dependency_graph import DependencyGraph, GraphStructure
from .order_model import OrderMove
from .sdar_t import ArmAction, ArmState, ArmTask, Gripper, Stage, SubTask, SubTaskKind, TaskPlan

_SHAPES = {ObjectMsg.BOX: Shape.BOX, ObjectMsg.CYLINDER: Shape.CYLINDER}
# Arrangements are SE(2) poses in the table frame; "" (unset) is read as `table`.
TABLE_FRAME = "table"
_SHAPE_CODES = {v: k for k, v in _SHAPES.items()}


def arrangement_from_msg(
    msg: ArrangementMsg, *, name: str
) -> tuple[dict[int, ObjectSpec], dict[int, Pose2]]:
    """Objects and poses of an Arrangement message; ``name`` labels errors.

    Raises:
        ValueError: a frame other than ``table``, a duplicate id, an unknown shape or a
            non-finite number (the message names the object).
    """
    frame = msg.header.frame_id
    if frame not in ("", TABLE_FRAME):
        raise ValueError(
            f"{name}: header.frame_id is {frame!r}; arrangements are SE(2) poses in the "
            f"'{TABLE_FRAME}' frame (transform them before sending)"
        )
    objects: dict[int, ObjectSpec] = {}
    poses: dict[int, Pose2] = {}
    for obj in msg.objects:
        oid = int(obj.id)
        if oid in objects:
            raise ValueError(f"{name}: duplicate object id {oid}")
        if obj.shape not in _SHAPES:
            raise ValueError(f"{name}: object {oid} has unknown shape code {obj.shape}")
        size = tuple(float(v) for v in obj.size)
        if not all(math.isfinite(v) for v in size):
            raise ValueError(f"{name}: object {oid} has a non-finite size {list(size)}")
        pose = Pose2(float(obj.pose.x), float(obj.pose.y), float(obj.pose.theta))
        if not pose.is_finite():
            raise ValueError(f"{name}: object {oid} has a non-finite pose {pose.as_list()}")
        objects[oid] = ObjectSpec(oid, _SHAPES[obj.shape], size)  # type: ignore[arg-type]
        poses[oid] = pose
    return objects, poses


def arrangement_to_msg(
    objects: Mapping[int, ObjectSpec], poses: Mapping[int, Pose2], *, frame_id: str = "table"
) -> ArrangementMsg:
    """An Arrangement message (header stamp left zero)."""
    msg = ArrangementMsg()
    msg.header.frame_id = frame_id
    for oid in sorted(poses):
        spec = objects[oid]
        o = ObjectMsg()
        o.id = oid
        o.shape = _SHAPE_CODES[spec.shape]
        o.size = [float(v) for v in spec.size]
        o.pose = Pose2D(x=poses[oid].x, y=poses[oid].y, theta=poses[oid].theta)
        msg.objects.append(o)
    return msg


def problem_from_msgs(
    current: ArrangementMsg, goal: ArrangementMsg
) -> tuple[dict[int, ObjectSpec], dict[int, Pose2], dict[int, Pose2]]:
    """Objects, current and goal poses; the two arrangements must name the same objects."""
    objects, now = arrangement_from_msg(current, name="current")
    goal_objects, target = arrangement_from_msg(goal, name="goal")
    unknown = sorted(set(target) - set(now))
    if unknown:
        raise ValueError(f"goal names object(s) {unknown} not in the current arrangement")
    missing = sorted(set(now) - set(target))
    if missing:
        raise ValueError(f"goal has no pose for object(s) {missing}")
    for oid, spec in goal_objects.items():
        if spec.shape is not objects[oid].shape or any(
            abs(a - b) > 1e-6 for a, b in zip(spec.size, objects[oid].size, strict=True)
        ):
            raise ValueError(f"object {oid} has a different shape or size in goal and current")
    return objects, now, target


def arm_state_from_msg(msg: ArmStateMsg, *, arm: str) -> ArmState:
    """ArmState message → core ArmState.

    Raises:
        ValueError: the ``arm`` field names another arm, an unknown code, a non-finite
            angle, or a state that contradicts itself (holding with an open gripper).
    """
    where = f"{arm}_state"
    if msg.arm not in ("", arm):
        raise ValueError(
            f"{where}: field arm is {msg.arm!r}, expected {arm!r} (or empty): {where} "
            f"describes the {arm} arm"
        )
    if msg.stage == ArmStateMsg.TO_GOAL and msg.object_id < 0:
        raise ValueError(f"{where}: stage TO_GOAL (holding) but no object_id")
    if msg.stage == ArmStateMsg.TO_GOAL and msg.gripper == ArmStateMsg.GRIPPER_OPEN:
        raise ValueError(
            f"{where}: holds object {msg.object_id} (stage TO_GOAL) with an open gripper"
        )
    if msg.stage == ArmStateMsg.TO_START and msg.gripper == ArmStateMsg.GRIPPER_CLOSED:
        raise ValueError(
            f"{where}: gripper closed while heading to pick (stage TO_START): an arm "
            "closes only on the object it holds"
        )
    if msg.stage not in (ArmStateMsg.TO_START, ArmStateMsg.TO_GOAL):
        raise ValueError(f"{arm} arm: unknown stage {msg.stage}")
    if msg.gripper not in (ArmStateMsg.GRIPPER_OPEN, ArmStateMsg.GRIPPER_CLOSED):
        raise ValueError(f"{arm} arm: unknown gripper state {msg.gripper}")
    if not (math.isfinite(msg.grasp_angle) and math.isfinite(msg.grasp_yaw)):
        raise ValueError(f"{arm} arm: non-finite grasp angle")
    return ArmState(
        stage=Stage(msg.stage),
        gripper=Gripper(msg.gripper),
        object_id=None if msg.object_id < 0 else int(msg.object_id),
        grasp_angle=float(msg.grasp_angle),
        grasp_yaw=float(msg.grasp_yaw),
        to_buffer=bool(msg.to_buffer),
    )


def arm_states_from_msgs(
    left: ArmStateMsg, right: ArmStateMsg, object_ids
) -> tuple[ArmState, ArmState]:
    """Both arm states, checked against each other and the objects on the table.

    Raises:
        ValueError: as :func:`arm_state_from_msg`, or an object that is not in the
            arrangement, or both arms naming the same object.
    """
    states = {}
    for arm, msg in (("left", left), ("right", right)):
        state = arm_state_from_msg(msg, arm=arm)
        if state.object_id is not None and state.object_id not in object_ids:
            raise ValueError(
                f"{arm}_state: object {state.object_id} is not in the current arrangement"
            )
        states[arm] = state
    a, b = states["left"].object_id, states["right"].object_id
    if a is not None and a == b:
        raise ValueError(f"left_state and right_state both name object {a}")
    return states["left"], states["right"]


def arm_state_to_msg(state: ArmState, *, arm: str) -> ArmStateMsg:
    """Core ArmState → message."""
    return ArmStateMsg(
        arm=arm,
        stage=state.stage.value,
        gripper=state.gripper.value,
        object_id=ArmStateMsg.NO_OBJECT if state.object_id is None else state.object_id,
        grasp_angle=state.grasp_angle,
        grasp_yaw=state.grasp_yaw,
        to_buffer=state.to_buffer,
    )


def arm_task_to_msg(task: ArmTask) -> ArmTaskMsg:
    """Core ArmTask → message."""
    return ArmTaskMsg(
        action=task.action.value,
        object_id=ArmTaskMsg.NO_OBJECT if task.object_id is None else task.object_id,
        to_buffer=task.to_buffer,
    )


def arm_task_from_msg(msg: ArmTaskMsg) -> ArmTask:
    """ArmTask message → core."""
    action = ArmAction(msg.action)
    if action is ArmAction.PICK_AND_PLACE and msg.object_id < 0:
        raise ValueError("PICK_AND_PLACE arm task without an object id")
    return ArmTask(action, None if msg.object_id < 0 else int(msg.object_id), bool(msg.to_buffer))


def sub_task_to_msg(sub: SubTask) -> SubTaskMsg:
    """Core SubTask → message."""
    return SubTaskMsg(
        kind=sub.kind.value, left=arm_task_to_msg(sub.left), right=arm_task_to_msg(sub.right)
    )


def sub_task_from_msg(msg: SubTaskMsg) -> SubTask:
    """SubTask message → core."""
    return SubTask(SubTaskKind(msg.kind), arm_task_from_msg(msg.left), arm_task_from_msg(msg.right))


def task_plan_to_msg(plan: TaskPlan) -> TaskPlanMsg:
    """Core TaskPlan → message."""
    return TaskPlanMsg(
        candidates=[sub_task_to_msg(c) for c in plan.candidates],
        left_gripper_action=plan.left_gripper.value,
        right_gripper_action=plan.right_gripper.value,
        need_buffer=plan.need_buffer,
        order=[] if plan.order is None else [order_move_to_msg(m) for m in plan.order.moves],
        keeping=plan.keeping,
    )


def order_move_to_msg(move: OrderMove) -> OrderMoveMsg:
    """Core OrderMove → message."""
    swap = OrderMoveMsg.NO_SWAP if move.swap_with is None else move.swap_with
    return OrderMoveMsg(object_id=move.object_id, to_buffer=move.to_buffer, swap_with=swap)


def order_move_from_msg(msg: OrderMoveMsg) -> OrderMove:
    """OrderMove message → core."""
    swap = None if msg.swap_with == OrderMoveMsg.NO_SWAP else int(msg.swap_with)
    return OrderMove(int(msg.object_id), bool(msg.to_buffer), swap)


def graph_to_msg(
    graph: DependencyGraph | None, structure: GraphStructure | None
) -> DependencyGraphMsg:
    """Dependency-graph summary message."""
    msg = DependencyGraphMsg()
    if graph is None or structure is None:
        return msg
    msg.done = sorted(graph.done)
    msg.independent = list(structure.independent)
    msg.chains = [IdGroup(ids=list(c)) for c in structure.chains]
    msg.cycles = [IdGroup(ids=list(c)) for c in structure.cycles]
    edges = graph.edges()
    msg.edge_from = [e[0] for e in edges]
    msg.edge_to = [e[1] for e in edges]
    return msg
