"""System test: the task planner executable answers /sdar/plan_task over DDS."""

import math

import pytest
from harness import call_service
from helpers import arrangements, running_example

from sdar_interfaces.msg import ArmState, SubTask
from sdar_interfaces.srv import PlanTask

pytestmark = pytest.mark.system


def _request(start, goal):
    req = PlanTask.Request()
    req.current, req.goal = start, goal
    req.left_state = ArmState(arm="left", object_id=ArmState.NO_OBJECT)
    req.right_state = ArmState(arm="right", object_id=ArmState.NO_OBJECT)
    return req


def test_task_planner_process_serves_good_and_bad_requests(launch, client_node):
    node = launch("sdar_task_planner", "task_planner_node", max_candidates=6)
    start, goal = arrangements(running_example())

    def fresh_goal():
        return arrangements(running_example())[1]

    resp = call_service(client_node, PlanTask, "/sdar/plan_task", _request(start, goal))
    assert resp.status == PlanTask.Response.SUCCESS, resp.message
    first = resp.plan.candidates[0]
    assert first.kind == SubTask.KIND_INDEPENDENT
    # Two of the objects whose goals are free now (the independent 7 and 8, the chain's
    # head 4): the first step of the fewest dual-arm steps for the searched order (here
    # 7 with 4, then 5 with 8: five steps for ten actions, T_LB).
    pair = {first.left.object_id, first.right.object_id}
    assert len(pair) == 2 and pair <= {4, 7, 8}
    assert len(resp.plan.candidates) == 6  # the node's max_candidates parameter
    assert not resp.plan.need_buffer  # cycle pairs rank after the six buffer-free pairs
    req = _request(start, goal)
    req.max_candidates = 20
    resp = call_service(client_node, PlanTask, "/sdar/plan_task", req)
    assert resp.plan.need_buffer
    cycle = [c for c in resp.plan.candidates if c.kind == SubTask.KIND_CYCLE]
    assert cycle and all(c.left.to_buffer != c.right.to_buffer for c in cycle)
    assert [list(c.ids) for c in resp.graph.cycles] == [[0, 1, 2, 3]]
    assert [list(c.ids) for c in resp.graph.chains] == [[4, 5, 6]]
    assert list(resp.graph.independent) == [7, 8]

    # Bad requests get an error status naming the problem; the node keeps serving.
    bad_goal = fresh_goal()
    bad_goal.objects[0].id = 42
    resp = call_service(client_node, PlanTask, "/sdar/plan_task", _request(start, bad_goal))
    assert resp.status == PlanTask.Response.INVALID_REQUEST
    assert "42" in resp.message

    nan_goal = fresh_goal()
    nan_goal.objects[3].pose.x = math.nan
    resp = call_service(client_node, PlanTask, "/sdar/plan_task", _request(start, nan_goal))
    assert resp.status == PlanTask.Response.INVALID_REQUEST
    assert "non-finite" in resp.message

    overlap = fresh_goal()
    overlap.objects[1].pose.x = overlap.objects[0].pose.x
    overlap.objects[1].pose.y = overlap.objects[0].pose.y
    resp = call_service(client_node, PlanTask, "/sdar/plan_task", _request(start, overlap))
    assert resp.status == PlanTask.Response.INFEASIBLE
    assert "objects 0 and 1 overlap" in resp.message

    resp = call_service(client_node, PlanTask, "/sdar/plan_task", _request(goal, goal))
    assert resp.status == PlanTask.Response.ALREADY_DONE
    assert node.alive()
