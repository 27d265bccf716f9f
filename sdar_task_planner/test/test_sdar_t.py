import pytest
from sdar_task_planner.arrangement import ObjectSpec, Pose2, Shape
from sdar_task_planner.sdar_t import (
    ArmAction,
    ArmState,
    GripperAction,
    Stage,
    SubTaskKind,
    TaskPlannerOptions,
    plan_next_step,
)
from sdar_task_planner.task_only import plan_task_only

BOX = (0.04, 0.04, 0.05)


def _objects(n):
    return {i: ObjectSpec(i, Shape.BOX, BOX) for i in range(n)}


def test_running_example_first_step_candidates(running_example, limits):
    inst = running_example
    plan = plan_next_step(
        inst.objects,
        inst.start,
        inst.goal,
        ArmState(),
        ArmState(),
        TaskPlannerOptions(margin=limits.clearance),
    )
    assert plan.left_gripper is GripperAction.CLOSE
    assert plan.right_gripper is GripperAction.CLOSE
    first = plan.candidates[0]
    assert first.kind is SubTaskKind.INDEPENDENT
    assert set(first.object_ids) == {7, 8}
    assert len(plan.candidates) > 2  # several candidates, not a single pairing
    pairs = {frozenset(c.object_ids) for c in plan.candidates}
    assert frozenset({4, 5}) in pairs  # the terminal pair of the chain 6 -> 5 -> 4
    cycle = [c for c in plan.candidates if c.kind is SubTaskKind.CYCLE]
    assert cycle and all(c.buffers == 1 for c in cycle)
    assert plan.need_buffer


def test_running_example_plan(running_example, limits):
    res = plan_task_only(
        running_example, limits, options=TaskPlannerOptions(margin=limits.clearance)
    )
    assert res.success
    assert [s.kind for s in res.steps] == ["independent", "chain", "cycle", "chain", "chain"]
    assert res.actions == 10 == res.bounds.single_arm_actions
    assert len(res.steps) == res.bounds.step_lower_bound == 5
    assert res.buffer_moves == 1
    for oid, pose in res.final.items():
        assert pose == running_example.goal[oid]


def test_two_cycle_is_a_swap_without_buffer(limits):
    objects = _objects(2)
    start = {0: Pose2(-0.05, 0.0, 0.0), 1: Pose2(0.05, 0.0, 0.0)}
    goal = {0: Pose2(0.05, 0.0, 0.3), 1: Pose2(-0.05, 0.0, -0.3)}
    plan = plan_next_step(objects, start, goal, ArmState(), ArmState())
    assert plan.candidates[0].kind is SubTaskKind.SWAP
    assert plan.candidates[0].buffers == 0
    assert not plan.need_buffer
    # The left arm takes the object whose start and goal lie more to the left.
    assert plan.candidates[0].left.object_id in (0, 1)


def test_one_object_left_other_arm_retracts():
    objects = _objects(1)
    plan = plan_next_step(
        objects, {0: Pose2(0.1, 0, 0)}, {0: Pose2(0.1, 0.1, 0)}, ArmState(), ArmState()
    )
    first = plan.candidates[0]
    assert first.kind is SubTaskKind.SINGLE
    assert first.right.object_id == 0  # on the right side of the table
    assert first.left.action is ArmAction.RETRACT


def test_both_to_goal_open_both_and_keep_assignments():
    objects = _objects(2)
    start = {0: Pose2(-0.05, 0.0, 0.0), 1: Pose2(0.05, 0.0, 0.0)}
    left = ArmState(stage=Stage.TO_GOAL, object_id=1, grasp_angle=0.2)
    right = ArmState(stage=Stage.TO_GOAL, object_id=0, to_buffer=True)
    plan = plan_next_step(objects, start, start, left, right)
    assert plan.left_gripper is GripperAction.OPEN and plan.right_gripper is GripperAction.OPEN
    (only,) = plan.candidates
    assert only.kind is SubTaskKind.PLACE
    assert only.left.object_id == 1 and only.right.object_id == 0 and only.right.to_buffer
    assert plan.need_buffer


def test_everything_at_goal_is_done():
    objects = _objects(2)
    poses = {0: Pose2(-0.05, 0.0, 0.0), 1: Pose2(0.05, 0.0, 0.0)}
    plan = plan_next_step(objects, poses, poses, ArmState(), ArmState())
    assert plan.done and plan.left_gripper is GripperAction.NONE


@pytest.mark.parametrize(
    ("left", "right", "message"),
    [
        (ArmState(object_id=7), ArmState(), "unknown object 7"),
        (ArmState(stage=Stage.TO_GOAL), ArmState(), "holds no object"),
        (ArmState(object_id=0), ArmState(object_id=0), "both arms"),
        (ArmState(stage=Stage.TO_GOAL, object_id=0), ArmState(object_id=1), "same stage"),
    ],
)
def test_inconsistent_arm_states_are_rejected(left, right, message):
    objects = _objects(2)
    poses = {0: Pose2(-0.05, 0.0, 0.0), 1: Pose2(0.05, 0.0, 0.0)}
    with pytest.raises(ValueError, match=message):
        plan_next_step(objects, poses, {0: poses[1], 1: poses[0]}, left, right)


def test_mismatched_object_sets_are_rejected():
    objects = _objects(2)
    with pytest.raises(ValueError, match="only in goal"):
        plan_next_step(
            objects,
            {0: Pose2(0, 0, 0)},
            {0: Pose2(0, 0, 0), 1: Pose2(0.1, 0, 0)},
            ArmState(),
            ArmState(),
        )
