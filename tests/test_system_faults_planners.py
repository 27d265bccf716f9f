"""System faults: task_planner_node and motion_planner_node refuse bad requests and goals.

One task planner and one motion planner serve the module. Each case asserts the status
and a message naming the offending field, arm, joint or object, then a good request
(PlanTask, PlanMotion or a short PLAN_ONLY Rearrange) must succeed.
"""

from __future__ import annotations

import copy
import math
import time

import pytest
from harness import (
    NODE_START_TIMEOUT,
    Launcher,
    call_service,
    get_parameters,
    run_action,
    send_goal,
    set_parameters,
    spin_until,
    spin_while,
)
from helpers import running_example
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sdar_task_planner.arrangement import Instance
from sdar_task_planner.conversions import arrangement_to_msg
from sdar_task_planner.plan_format import read_plan
from sensor_msgs.msg import JointState

from sdar_interfaces.action import Rearrange
from sdar_interfaces.msg import ArmState, Arrangement
from sdar_interfaces.srv import PlanMotion, PlanTask

pytestmark = pytest.mark.system

HOME = [2.6252, -2.2088, 2.0663, -1.4283, -1.5708, -2.0871]
JOINTS = [
    f"{arm}_{j}"
    for arm in ("left", "right")
    for j in (
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    )
]
REARRANGE_TIMEOUT = 120.0


def small_instance() -> Instance:
    """Objects 7 and 8 of the running example: one independent step."""
    inst = running_example()
    keep = (7, 8)
    return Instance(
        name="two_free",
        category="custom",
        objects={i: inst.objects[i] for i in keep},
        start={i: inst.start[i] for i in keep},
        goal={i: inst.goal[i] for i in keep},
    )


def arrangements(inst: Instance | None = None):
    inst = inst or small_instance()
    return arrangement_to_msg(inst.objects, inst.start), arrangement_to_msg(inst.objects, inst.goal)


def arm_states():
    return (
        ArmState(arm="left", object_id=ArmState.NO_OBJECT),
        ArmState(arm="right", object_id=ArmState.NO_OBJECT),
    )


def plan_task_request() -> PlanTask.Request:
    start, goal = arrangements()
    req = PlanTask.Request(current=start, goal=goal)
    req.left_state, req.right_state = arm_states()
    return req


class Planners:
    def __init__(self, node, tasks, motion) -> None:
        self.node, self.tasks, self.motion = node, tasks, motion
        self.plan = self.plan_task(plan_task_request())
        assert self.plan.status == PlanTask.Response.SUCCESS, self.plan.message

    def plan_task(self, request):
        return call_service(self.node, PlanTask, "/sdar/plan_task", request)

    def plan_motion_request(self) -> PlanMotion.Request:
        start, goal = arrangements()
        req = PlanMotion.Request(
            task_plan=copy.deepcopy(self.plan.plan),
            current=start,
            goal=goal,
            joint_state=JointState(name=list(JOINTS), position=HOME + HOME),
            allow_fallbacks=True,
        )
        req.left_state, req.right_state = arm_states()
        return req

    def plan_motion(self, request):
        return call_service(self.node, PlanMotion, "/sdar/plan_motion", request, timeout=60.0)

    def good_task(self) -> None:
        resp = self.plan_task(plan_task_request())
        assert resp.status == PlanTask.Response.SUCCESS, resp.message
        assert self.tasks.alive()

    def good_motion(self) -> None:
        resp = self.plan_motion(self.plan_motion_request())
        assert resp.status == PlanMotion.Response.SUCCESS, resp.message
        assert self.motion.alive()

    def rearrange(self, goal, timeout: float = REARRANGE_TIMEOUT):
        return run_action(self.node, Rearrange, "/sdar/rearrange", goal, timeout=timeout)

    def good_rearrange(self, plan_file) -> None:
        """A good goal succeeds and writes its plan (start = goal: no motion planning, so
        the check does not depend on how long SDAR-M takes)."""
        _, goal = arrangements()
        result = self.rearrange(
            Rearrange.Goal(
                start=goal, goal=goal, mode=Rearrange.Goal.PLAN_ONLY, plan_file=str(plan_file)
            )
        )
        assert result.status == Rearrange.Result.SUCCEEDED, result.message
        assert read_plan(plan_file)["status"] == "SUCCEEDED"


@pytest.fixture(scope="module")
def planners(tmp_path_factory, ros_context):
    import rclpy

    logs = tmp_path_factory.mktemp("planner_faults")
    launcher = Launcher(logs)
    tasks = launcher.start(
        "sdar_task_planner", "task_planner_node", output_dir=str(logs), observe_timeout=5.0
    )
    motion = launcher.start("sdar_motion_planner", "motion_planner_node")
    node = rclpy.create_node(f"faults_planner_client_{time.monotonic_ns()}", context=ros_context)
    try:
        yield Planners(node, tasks, motion)
    finally:
        node.destroy_node()
        launcher.stop()


def _arm(state: ArmState, **fields) -> ArmState:
    for k, v in fields.items():
        setattr(state, k, v)
    return state


def _edit_task(fn):
    req = plan_task_request()
    fn(req)
    return req


def _goal_pose(req, oid, **xyz):
    obj = next(o for o in req.goal.objects if o.id == oid)
    for k, v in xyz.items():
        setattr(obj.pose, k, v)


ARM_STATES = [
    ("left-state-names-the-right-arm", lambda r: _arm(r.left_state, arm="right"),
     ["left_state: field arm is 'right'"]),
    ("holding-with-an-open-gripper",
     lambda r: _arm(r.right_state, stage=ArmState.TO_GOAL, object_id=7,
                    gripper=ArmState.GRIPPER_OPEN),
     ["right_state: holds object 7", "open gripper"]),
    ("holding-nothing", lambda r: _arm(r.left_state, stage=ArmState.TO_GOAL,
                                       gripper=ArmState.GRIPPER_CLOSED),
     ["left_state: stage TO_GOAL (holding) but no object_id"]),
    ("closed-while-heading-to-pick",
     lambda r: _arm(r.left_state, object_id=7, gripper=ArmState.GRIPPER_CLOSED),
     ["left_state: gripper closed while heading to pick"]),
    ("holding-an-unknown-object",
     lambda r: _arm(r.right_state, stage=ArmState.TO_GOAL, object_id=42,
                    gripper=ArmState.GRIPPER_CLOSED),
     ["right_state: object 42 is not in the current arrangement"]),
    ("both-arms-on-one-object",
     lambda r: (_arm(r.left_state, object_id=7), _arm(r.right_state, object_id=7)),
     ["both name object 7"]),
    ("unknown-stage", lambda r: _arm(r.left_state, stage=5), ["left arm: unknown stage 5"]),
    ("nan-grasp-angle", lambda r: _arm(r.right_state, grasp_angle=math.nan),
     ["right arm: non-finite grasp angle"]),
]  # fmt: skip

TASK_CASES = [
    *[(f"plan-task-{n}", f, PlanTask.Response.INVALID_REQUEST, w) for n, f, w in ARM_STATES],
    ("plan-task-goal-off-the-workspace", lambda r: _goal_pose(r, 8, x=0.6),
     PlanTask.Response.INFEASIBLE, ["goal: object 8 lies outside the workspace"]),
    ("plan-task-goal-in-another-frame",
     lambda r: setattr(r.goal.header, "frame_id", "base_link"),
     PlanTask.Response.INVALID_REQUEST, ["goal: header.frame_id is 'base_link'"]),
    ("plan-task-nan-goal", lambda r: _goal_pose(r, 7, theta=math.inf),
     PlanTask.Response.INVALID_REQUEST, ["goal: object 7 has a non-finite pose"]),
]  # fmt: skip


@pytest.mark.parametrize(
    ("edit", "status", "words"), [c[1:] for c in TASK_CASES], ids=[c[0] for c in TASK_CASES]
)
def test_bad_plan_task_request_is_refused(planners, edit, status, words):
    resp = planners.plan_task(_edit_task(edit))
    assert resp.status == status, resp.message
    for word in words:
        assert word in resp.message, resp.message
    planners.good_task()


def _edit_motion(planners, fn):
    req = planners.plan_motion_request()
    fn(req)
    return req


def _joint(req, j: int, value: float):
    positions = list(req.joint_state.position)
    positions[j] = value
    req.joint_state.position = positions


def _drop_joint(req):
    req.joint_state = JointState(name=JOINTS[1:], position=(HOME + HOME)[1:])


MOTION_CASES = [
    ("plan-motion-joint-beyond-limit", lambda r: _joint(r, 2, 3.3),
     ["left_elbow_joint = 3.3000 rad is outside its limits"]),
    ("plan-motion-nan-joint", lambda r: _joint(r, 10, math.nan),
     ["non-finite position for right_wrist_2_joint"]),
    ("plan-motion-missing-joint", _drop_joint, ["lacks joint(s) ['left_shoulder_pan_joint']"]),
    ("plan-motion-goal-off-the-workspace", lambda r: _goal_pose(r, 7, y=-0.45),
     ["goal: object 7 lies outside the workspace"]),
    ("plan-motion-right-state-names-the-left-arm",
     lambda r: _arm(r.right_state, arm="left"), ["right_state: field arm is 'left'"]),
    ("plan-motion-holding-with-an-open-gripper",
     lambda r: _arm(r.left_state, stage=ArmState.TO_GOAL, object_id=8),
     ["left_state: holds object 8", "open gripper"]),
    ("plan-motion-empty-task-plan", lambda r: setattr(r.task_plan, "candidates", []),
     ["task_plan has no candidates"]),
    ("plan-motion-current-in-another-frame",
     lambda r: setattr(r.current.header, "frame_id", "world"),
     ["current: header.frame_id is 'world'"]),
]  # fmt: skip


@pytest.mark.parametrize(
    ("edit", "words"), [c[1:] for c in MOTION_CASES], ids=[c[0] for c in MOTION_CASES]
)
def test_bad_plan_motion_request_is_refused(planners, edit, words):
    resp = planners.plan_motion(_edit_motion(planners, edit))
    assert resp.status == PlanMotion.Response.INVALID_REQUEST, resp.message
    for word in words:
        assert word in resp.message, resp.message
    planners.good_motion()


def _rearrange_goal(**fields) -> Rearrange.Goal:
    start, goal = arrangements()
    out = Rearrange.Goal(start=start, goal=goal, mode=Rearrange.Goal.PLAN_ONLY)
    for k, v in fields.items():
        setattr(out, k, v)
    return out


def _foreign_goal():
    goal = _rearrange_goal()
    goal.goal.header.frame_id = "world"
    return goal


def test_rearrange_refuses_a_plan_file_it_cannot_write(planners, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory\n")
    result = planners.rearrange(_rearrange_goal(plan_file=str(blocker / "plan.json")))
    assert result.status == Rearrange.Result.INVALID_GOAL, result.message
    assert "plan_file" in result.message and "a_file" in result.message
    planners.good_rearrange(tmp_path / "good.json")


def test_rearrange_refuses_a_plan_file_that_is_a_directory(planners, tmp_path):
    result = planners.rearrange(_rearrange_goal(plan_file=str(tmp_path)))
    assert result.status == Rearrange.Result.INVALID_GOAL, result.message
    assert f"{tmp_path} is a directory" in result.message
    planners.good_rearrange(tmp_path / "good.json")


@pytest.mark.parametrize(
    ("goal", "words"),
    [
        (_foreign_goal, ["goal: header.frame_id is 'world'"]),
        (lambda: _rearrange_goal(mode=7), ["unknown mode 7"]),
    ],
    ids=["rearrange-goal-in-another-frame", "rearrange-unknown-mode"],
)
def test_rearrange_refuses_a_bad_goal(planners, tmp_path, goal, words):
    result = planners.rearrange(goal())
    assert result.status == Rearrange.Result.INVALID_GOAL, result.message
    for word in words:
        assert word in result.message, result.message
    planners.good_rearrange(tmp_path / "good.json")


def test_a_second_rearrange_goal_is_busy_naming_the_active_goal(planners, tmp_path):
    # The first goal has no start and nobody publishes /sdar/objects yet: it waits
    # (observe_timeout, 5 s) while the second arrives. (Runs before the best-effort test.)
    _, goal = arrangements()
    client, first = send_goal(
        planners.node,
        Rearrange,
        "/sdar/rearrange",
        Rearrange.Goal(
            goal=goal, mode=Rearrange.Goal.PLAN_ONLY, plan_file=str(tmp_path / "a.json")
        ),
    )
    try:
        assert first.accepted
        second = planners.rearrange(_rearrange_goal(plan_file=str(tmp_path / "second.json")))
        assert second.status == Rearrange.Result.BUSY, second.message
        assert f"goal {bytes(first.goal_id.uuid).hex()[:8]} is running" in second.message
        assert not (tmp_path / "second.json").exists()
        outcome = spin_until(planners.node, first.get_result_async(), REARRANGE_TIMEOUT).result
        assert outcome.status == Rearrange.Result.OBSERVATION_FAILED, outcome.message
    finally:
        client.destroy()
    planners.good_rearrange(tmp_path / "good.json")


def test_rearrange_observes_a_best_effort_objects_publisher(planners, tmp_path):
    """A perception node publishing /sdar/objects best effort is heard (empty start)."""
    _, goal = arrangements()
    seen = copy.deepcopy(goal)  # the table already shows the goal: no planning needed
    publisher = planners.node.create_publisher(
        Arrangement, "/sdar/objects", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    )
    timer = planners.node.create_timer(0.1, lambda: publisher.publish(seen))
    try:
        assert spin_while(
            planners.node, lambda: publisher.get_subscription_count() == 0, NODE_START_TIMEOUT
        )
        result = planners.rearrange(
            Rearrange.Goal(
                goal=goal, mode=Rearrange.Goal.PLAN_ONLY, plan_file=str(tmp_path / "seen.json")
            )
        )
        assert result.status == Rearrange.Result.SUCCEEDED, result.message
        assert result.metrics.steps == 0 and len(result.final_arrangement.objects) == 2
    finally:
        planners.node.destroy_timer(timer)
        planners.node.destroy_publisher(publisher)
    planners.good_task()


PARAMETERS = [
    ("max-candidates-applied", "/task_planner", {"max_candidates": 1}, True, ""),
    ("service-timeout-negative-refused", "/task_planner", {"service_timeout": -1.0}, False,
     "service_timeout out of range"),
    ("task-cell-file-read-only-refused", "/task_planner", {"cell_file": "/x.yaml"}, False,
     "read-only parameter: cell_file"),
    ("ompl-timeout-zero-refused", "/motion_planner", {"ompl_timeout": 0.0}, False,
     "parameter 'ompl_timeout' = 0.0: expected a value > 0"),
    ("ompl-checks-zero-refused", "/motion_planner", {"ompl_checks": 0}, False,
     "ompl_checks out of range"),
    ("together-tries-applied", "/motion_planner", {"together_tries": 2}, True, ""),
    ("approach-angles-empty-refused", "/motion_planner", {"approach_angles": []}, False,
     "Wrong parameter type"),
    ("buffer-candidates-applied", "/motion_planner", {"buffer_candidates": 4}, True, ""),
]  # fmt: skip


@pytest.mark.parametrize(
    ("target", "values", "applied", "reason"),
    [c[1:] for c in PARAMETERS],
    ids=[c[0] for c in PARAMETERS],
)
def test_run_time_parameter_changes_are_applied_or_refused(
    planners, target, values, applied, reason
):
    name = next(iter(values))
    (before,) = get_parameters(planners.node, target, [name])
    (result,) = set_parameters(planners.node, target, values)
    assert result.successful == applied, result.reason
    assert reason in result.reason
    if applied:
        assert get_parameters(planners.node, target, [name]) == [values[name]]
        if name == "max_candidates":  # applied: PlanTask answers with one candidate
            resp = planners.plan_task(plan_task_request())
            assert len(resp.plan.candidates) == 1, resp.message
        set_parameters(planners.node, target, {name: before})
    if target == "/task_planner":
        planners.good_task()
    else:
        planners.good_motion()
