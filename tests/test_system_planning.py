"""System test: task planner and motion planner processes, PlanMotion and plan-only Rearrange."""

import copy
import json
from pathlib import Path

import pytest
from harness import NODE_START_TIMEOUT, call_service, run_action
from helpers import REPO, arrangements, running_example
from sensor_msgs.msg import JointState

from sdar_interfaces.action import Rearrange
from sdar_interfaces.msg import ArmState, DualArmMotion, OrderMove
from sdar_interfaces.srv import PlanMotion, PlanTask

pytestmark = pytest.mark.system

REARRANGE_TIMEOUT = 120.0


def _home_joint_state(names=None):
    from sdar_description.cell import load_cell

    cell = load_cell(REPO / "config" / "cell.yaml")
    return JointState(name=names or cell.joint_names(), position=cell.home_q.tolist())


def _arm_states():
    return (
        ArmState(arm="left", object_id=ArmState.NO_OBJECT),
        ArmState(arm="right", object_id=ArmState.NO_OBJECT),
    )


def test_plan_motion_between_two_processes(launch, client_node):
    launch("sdar_task_planner", "task_planner_node")
    launch("sdar_motion_planner", "motion_planner_node")
    start, goal = arrangements(running_example())
    task = PlanTask.Request(current=start, goal=goal)
    task.left_state, task.right_state = _arm_states()
    plan = call_service(client_node, PlanTask, "/sdar/plan_task", task).plan

    req = PlanMotion.Request(
        task_plan=plan,
        current=start,
        goal=goal,
        joint_state=_home_joint_state(),
        allow_fallbacks=True,
    )
    req.left_state, req.right_state = _arm_states()
    resp = call_service(client_node, PlanMotion, "/sdar/plan_motion", req, timeout=60.0)
    assert resp.status == PlanMotion.Response.SUCCESS, resp.message
    motion = resp.motion
    assert len(motion.trajectory.joint_names) == 12
    assert len(motion.trajectory.points) > 10
    assert motion.mode in (
        DualArmMotion.SYNCHRONOUS,
        DualArmMotion.UNTANGLED,
        DualArmMotion.SEQUENTIAL,
    )
    moved = {motion.left.object_id, motion.right.object_id} - {-1}
    # One of SDAR-T's candidates, the one named: two objects moved together (synchronous
    # motion is tried on every candidate before any falls back).
    chosen = plan.candidates[resp.chosen_candidate]
    assert moved == {chosen.left.object_id, chosen.right.object_id} - {-1}
    assert len(moved) == 2
    assert motion.sub_task.left.object_id == chosen.left.object_id
    closes = [e for e in motion.gripper_events if e.action == e.CLOSE]
    assert {e.object_id for e in closes} == moved
    after = {o.id: o.pose for o in resp.arrangement_after.objects}
    goals = {o.id: o.pose for o in goal.objects}
    for oid in moved:
        assert abs(after[oid].x - goals[oid].x) < 1e-9 and abs(after[oid].y - goals[oid].y) < 1e-9

    # SDAR-T's searched order travels with the plan; a malformed one is refused by name.
    assert plan.order and plan.keeping >= 1
    broken = copy.deepcopy(plan)
    broken.order = [*plan.order, OrderMove(object_id=77, to_buffer=False, swap_with=-1)]
    bad = copy.deepcopy(req)
    bad.task_plan = broken
    resp = call_service(client_node, PlanMotion, "/sdar/plan_motion", bad)
    assert resp.status == PlanMotion.Response.INVALID_REQUEST
    assert "task_plan.order" in resp.message and "[77]" in resp.message
    broken = copy.deepcopy(plan)
    broken.keeping = len(plan.candidates) + 1
    bad.task_plan = broken
    resp = call_service(client_node, PlanMotion, "/sdar/plan_motion", bad)
    assert resp.status == PlanMotion.Response.INVALID_REQUEST
    assert "keeping" in resp.message

    # Wrong joint names: a clear error, and the node keeps serving.
    bad = PlanMotion.Request(
        task_plan=plan,
        current=start,
        goal=goal,
        joint_state=_home_joint_state([f"j{i}" for i in range(12)]),
    )
    resp = call_service(client_node, PlanMotion, "/sdar/plan_motion", bad)
    assert resp.status == PlanMotion.Response.INVALID_REQUEST
    assert "lacks joint" in resp.message and "left_shoulder_pan_joint" in resp.message
    resp = call_service(client_node, PlanMotion, "/sdar/plan_motion", req, timeout=60.0)
    assert resp.status == PlanMotion.Response.SUCCESS

    # A start state in collision (left upper arm and forearm flat on the table).
    crashed = _home_joint_state()
    positions = list(crashed.position)
    positions[1] = positions[2] = 0.0
    crashed.position = positions
    req.joint_state = crashed
    resp = call_service(client_node, PlanMotion, "/sdar/plan_motion", req)
    assert resp.status == PlanMotion.Response.START_IN_COLLISION
    assert "collision" in resp.message and "left_" in resp.message


def _plan_only(client_node, start, goal, plan_file, feedback=None):
    """A PLAN_ONLY Rearrange goal with fallbacks, its plan written to ``plan_file``."""
    return run_action(
        client_node,
        Rearrange,
        "/sdar/rearrange",
        Rearrange.Goal(
            goal=goal,
            start=start,
            mode=Rearrange.Goal.PLAN_ONLY,
            plan_file=str(plan_file),
            allow_fallbacks=True,
        ),
        timeout=REARRANGE_TIMEOUT,
        feedback=feedback,
    )


def test_rearrange_plan_only_writes_a_valid_plan(launch, client_node, tmp_path):
    from sdar_description.cell import load_cell
    from sdar_motion_planner.validate import validate_plan

    launch("sdar_task_planner", "task_planner_node", output_dir=str(tmp_path))
    launch("sdar_motion_planner", "motion_planner_node")
    instance = running_example()
    start, goal = arrangements(instance)
    plan_file = tmp_path / "example.json"
    feedback = []
    result = _plan_only(client_node, start, goal, plan_file, feedback=feedback.append)
    assert result.status == Rearrange.Result.SUCCEEDED, result.message
    m = result.metrics
    assert m.steps == m.step_lower_bound == 5
    # The actions beyond SDAR-T's searched order, by reason, add up (here: none).
    assert m.searched_actions >= 0 and len(m.added_reasons) == len(m.added_actions)
    assert sum(m.added_actions) == m.actions - m.searched_actions
    assert result.plan_file == str(plan_file)
    assert feedback and feedback[0].feedback.objects_remaining == 9
    final = {o.id: o.pose for o in result.final_arrangement.objects}
    for oid, pose in instance.goal.items():
        assert abs(final[oid].x - pose.x) < 1e-6 and abs(final[oid].y - pose.y) < 1e-6
    doc = json.loads(Path(plan_file).read_text())
    cell = load_cell(REPO / "config" / "cell.yaml")
    validate_plan(instance, doc, cell)

    # A session starts from its own grippers, not from the fingers the node's last
    # request left: a PlanMotion caller leaves both grippers nearly closed (its start is
    # in collision, so nothing is planned), and the same goal gives the same plan.
    task = PlanTask.Request(current=start, goal=goal)
    task.left_state, task.right_state = _arm_states()
    other = PlanMotion.Request(
        task_plan=call_service(client_node, PlanTask, "/sdar/plan_task", task).plan,
        current=start,
        goal=goal,
    )
    crashed = list(cell.home_q)
    crashed[1] = crashed[2] = 0.0
    other.joint_state = JointState(
        name=[*cell.joint_names(), *cell.gripper_joint_names()],
        position=[*crashed, 0.04, 0.04],
    )
    other.left_state, other.right_state = _arm_states()
    resp = call_service(client_node, PlanMotion, "/sdar/plan_motion", other)
    assert resp.status == PlanMotion.Response.START_IN_COLLISION
    again = tmp_path / "again.json"
    result = _plan_only(client_node, start, goal, again)
    assert result.status == Rearrange.Result.SUCCEEDED, result.message
    redone = json.loads(again.read_text())
    for step, same in zip(doc["steps"], redone["steps"], strict=True):
        assert same["moves"] == step["moves"]
        assert same["gripper_events"] == step["gripper_events"]
        assert same["trajectory"] == step["trajectory"]

    # An infeasible goal is rejected with a message; the node keeps serving.
    bad_goal = arrangements(instance)[1]
    bad_goal.objects[1].pose = bad_goal.objects[0].pose
    result = run_action(
        client_node,
        Rearrange,
        "/sdar/rearrange",
        Rearrange.Goal(goal=bad_goal, start=start),
        timeout=30.0,
    )
    assert result.status == Rearrange.Result.INVALID_GOAL
    assert "objects 0 and 1 overlap" in result.message


def test_rearrange_reports_a_dead_motion_planner(launch, client_node, tmp_path):
    launch("sdar_task_planner", "task_planner_node", output_dir=str(tmp_path), service_timeout=10.0)
    motion = launch("sdar_motion_planner", "motion_planner_node")
    start, goal = arrangements(running_example())
    # Make sure the motion planner is up, then kill it as a crash would.
    probe = client_node.create_client(PlanMotion, "/sdar/plan_motion")
    assert probe.wait_for_service(timeout_sec=NODE_START_TIMEOUT)
    client_node.destroy_client(probe)
    motion.kill()
    result = run_action(
        client_node,
        Rearrange,
        "/sdar/rearrange",
        Rearrange.Goal(goal=goal, start=start),
        timeout=60.0,
    )
    assert result.status == Rearrange.Result.SERVICE_UNAVAILABLE
    assert "/sdar/plan_motion" in result.message
    # After a restart (once it is discoverable again) a new goal succeeds; a step may
    # take longer than the short timeout that made the dead planner quick to detect.
    launch("sdar_motion_planner", "motion_planner_node")
    probe = client_node.create_client(PlanMotion, "/sdar/plan_motion")
    assert probe.wait_for_service(timeout_sec=NODE_START_TIMEOUT)
    client_node.destroy_client(probe)
    from harness import set_parameters

    (applied,) = set_parameters(client_node, "/task_planner", {"service_timeout": 120.0})
    assert applied.successful, applied.reason
    result = run_action(
        client_node,
        Rearrange,
        "/sdar/rearrange",
        Rearrange.Goal(goal=goal, start=start, allow_fallbacks=True),
        timeout=REARRANGE_TIMEOUT,
    )
    assert result.status == Rearrange.Result.SUCCEEDED, result.message


def test_rearrange_cancel_between_steps(launch, client_node, tmp_path):
    from harness import action_goal, spin_until, spin_while

    launch("sdar_task_planner", "task_planner_node", output_dir=str(tmp_path))
    launch("sdar_motion_planner", "motion_planner_node")
    start, goal = arrangements(running_example())
    with action_goal(
        client_node,
        Rearrange,
        "/sdar/rearrange",
        Rearrange.Goal(goal=goal, start=start, allow_fallbacks=True),
    ) as (handle, feedback):
        # Cancel as soon as the first step is being planned.
        assert spin_while(client_node, lambda: not feedback, 30.0), "no feedback within 30 s"
        spin_until(client_node, handle.cancel_goal_async(), 30.0)
        result = spin_until(client_node, handle.get_result_async(), REARRANGE_TIMEOUT).result
    assert result.status == Rearrange.Result.CANCELED, result.message
    assert result.metrics.steps < result.metrics.step_lower_bound
