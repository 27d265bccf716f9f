"""System test: asynchronous plans executed by the driver shim, each arm on its own driver."""

import math

import numpy as np
import pytest
from harness import NODE_START_TIMEOUT, run_action, spin_while
from helpers import REPO
from test_system_execution import _execute

from sdar_interfaces.action import ExecuteDualArmMotion
from sdar_interfaces.msg import Arrangement, DualArmMotion

pytestmark = pytest.mark.system


@pytest.fixture(scope="module")
def s4(tmp_path_factory):
    """S4-s3, planned and made asynchronous: a block of two steps, arms overlapping.

    (S4-s0, used before, has no block with the draws seeded by the step's question.)
    """
    from sdar_description.cell import load_cell
    from sdar_motion_planner.async_schedule import make_asynchronous
    from sdar_motion_planner.tamp import plan_instance
    from sdar_task_planner.generators import generate
    from sdar_task_planner.grasp_constraints import GraspRoom
    from sdar_task_planner.instance_io import save_instance

    cell = load_cell(REPO / "config" / "cell.yaml")
    inst = generate("S", 4, 3, cell.tabletop, room=GraspRoom(cell))
    path = tmp_path_factory.mktemp("s4") / "s4.yaml"
    save_instance(inst, path)
    result = plan_instance(inst, cell, seed=0)
    assert result.success, result.message
    import json

    doc = make_asynchronous(json.loads(json.dumps(result.document(inst, cell))), inst, cell)
    return cell, inst, path, doc


def _overlaps(block) -> int:
    from sdar_motion_planner.validate import arm_moving

    t = np.asarray(block["trajectory"]["t"])
    qd = np.asarray(block["trajectory"]["qd"])
    count = 0
    for e in block["gripper_events"]:
        k = int(np.searchsorted(t, e["t"] - 1e-9))
        count += bool(arm_moving(qd, "right" if e["arm"] == "left" else "left")[k])
    return count


def test_shim_runs_an_asynchronous_plan_each_arm_on_its_own(launch, client_node, s4):
    """Every block of the plan through the shim on the simulated drivers: objects at goals."""
    cell, inst, path, doc = s4
    blocks = [b for b in doc["steps"] if b["mode"] == "asynchronous"]
    assert blocks and sum(_overlaps(b) for b in blocks) > 0
    launch("sdar_sim_bridge", "sim_bridge_node", instance_file=str(path), real_time_factor=2.0)
    launch("sdar_ur_driver_shim", "ur_driver_shim_node", use_sim_time=True)
    objects: dict = {}
    client_node.create_subscription(
        Arrangement, "/sdar/objects", lambda m: objects.__setitem__("latest", m), 10
    )
    assert spin_while(client_node, lambda: "latest" not in objects, NODE_START_TIMEOUT)
    from sdar_task_planner.rearrange_records import motion_from_step

    for block in doc["steps"]:  # synchronous blocks too: the shim runs both kinds
        motion = motion_from_step(block, cell.joint_names())
        res, feedback = _execute(client_node, motion)
        assert res.error_code == ExecuteDualArmMotion.Result.SUCCESSFUL, res.error_string
        assert feedback and max(f.progress for f in feedback) > 0.99
    spin_while(client_node, lambda: True, 1.0)  # keep observing while things settle
    seen = {o.id: o.pose for o in objects["latest"].objects}
    for oid, goal in inst.goal.items():
        pose = seen[oid]
        assert math.hypot(pose.x - goal.x, pose.y - goal.y) < 0.01, (oid, pose, goal)
        if inst.objects[oid].shape.value != "cylinder":
            err = abs((pose.theta - goal.theta + math.pi) % (2 * math.pi) - math.pi)
            assert err < 0.05, (oid, err)


def test_shim_refuses_an_asynchronous_grasp_while_its_arm_moves(launch, client_node, s4):
    from sdar_task_planner.rearrange_records import motion_from_step

    cell, _, path, doc = s4
    # The goal is refused before anything moves: any asynchronous block will do.
    block = next(b for b in doc["steps"] if b["mode"] == "asynchronous")
    motion = motion_from_step(block, cell.joint_names())
    assert motion.mode == DualArmMotion.ASYNCHRONOUS
    # Move the first grasp to an instant where its own arm moves.
    t = np.asarray(block["trajectory"]["t"])
    k, e = next((k, e) for k, e in enumerate(block["gripper_events"]) if e["action"] == "close")
    from sdar_motion_planner.validate import arm_moving

    moving = np.flatnonzero(
        arm_moving(np.asarray(block["trajectory"]["qd"]), e["arm"]) & (t < e["t"])
    )
    at = float(t[moving[len(moving) // 2]])
    motion.gripper_events[k].time_from_start.sec = int(at)
    motion.gripper_events[k].time_from_start.nanosec = round((at - int(at)) * 1e9)
    launch("sdar_sim_bridge", "sim_bridge_node", instance_file=str(path), real_time_factor=1.0)
    launch("sdar_ur_driver_shim", "ur_driver_shim_node", use_sim_time=True)
    res = run_action(
        client_node,
        ExecuteDualArmMotion,
        "/sdar/execute_motion",
        ExecuteDualArmMotion.Goal(motion=motion),
        timeout=60.0,
    )
    assert res.error_code == ExecuteDualArmMotion.Result.INVALID_GOAL
    assert "its own arm at rest" in res.error_string and e["arm"] in res.error_string


def test_rearrange_executes_asynchronously(launch, client_node, s4, tmp_path):
    """Rearrange EXECUTE with ``asynchronous``: blocks of per-arm timelines, objects at goals."""
    import json

    from test_system_end_to_end import _assert_at_goal, _goal, _observer, _start_cell

    from sdar_interfaces.action import Rearrange

    _, inst, path, _ = s4
    _start_cell(launch, path)
    _observer(client_node)
    phases: list = []
    res = run_action(
        client_node,
        Rearrange,
        "/sdar/rearrange",
        _goal(inst, tmp_path, asynchronous=True),
        timeout=900.0,
        feedback=lambda f: phases.append((f.feedback.phase, f.feedback.message)),
    )
    assert res.status == Rearrange.Result.SUCCEEDED, res.message
    _assert_at_goal(inst, res.final_arrangement)
    doc = json.loads((tmp_path / "executed.json").read_text())
    assert doc["timelines"]["format"] == "sdar-timelines/1"
    blocks = [s for s in doc["steps"] if s["mode"] == "asynchronous"]
    assert blocks, [s["mode"] for s in doc["steps"]]
    assert all("execution" in s for s in doc["steps"])
    # A block of one step keeps that step's kind; together they carry every planned move.
    assert all(s["kind"] == "async" for s in blocks)
    assert sum(len(s["moves"]) for s in doc["steps"]) == res.metrics.actions
    assert doc["metrics"]["makespan_s"] <= doc["metrics"]["synchronous_makespan_s"]
    assert any("asynchronous block" in m for _, m in phases)


def test_rearrange_plan_only_writes_an_asynchronous_plan(launch, client_node, s4, tmp_path):
    """PLAN_ONLY with ``asynchronous``: the plan file holds blocks that sdar validate accepts."""
    from sdar_motion_planner.validate import validate_plan
    from sdar_task_planner.conversions import arrangement_to_msg
    from sdar_task_planner.plan_format import read_plan

    from sdar_interfaces.action import Rearrange

    cell, inst, _, _ = s4
    launch("sdar_motion_planner", "motion_planner_node")
    launch("sdar_task_planner", "task_planner_node", service_timeout=120.0)
    goal = Rearrange.Goal(
        goal=arrangement_to_msg(inst.objects, inst.goal),
        start=arrangement_to_msg(inst.objects, inst.start),
        mode=Rearrange.Goal.PLAN_ONLY,
        allow_fallbacks=True,
        plan_file=str(tmp_path / "async.json"),
        asynchronous=True,
    )
    res = run_action(client_node, Rearrange, "/sdar/rearrange", goal, timeout=600.0)
    assert res.status == Rearrange.Result.SUCCEEDED, res.message
    doc = read_plan(tmp_path / "async.json")
    assert any(s["mode"] == "asynchronous" for s in doc["steps"])
    assert res.metrics.makespan_s == pytest.approx(doc["metrics"]["makespan_s"], abs=1e-3)
    # The file holds the motions that would run: its blocks take the plan's makespan (a
    # step re-timed per arm is written as its timelines, not as the step it came from).
    took = sum(float(s["trajectory"]["t"][-1]) for s in doc["steps"])
    assert took == pytest.approx(doc["metrics"]["makespan_s"], abs=1e-3)
    validate_plan(inst, doc, cell)


@pytest.mark.xfail(
    reason="timing under two test workers, as its synchronous twin in test_system_end_to_end: "
    "passes alone, but on a loaded run the observation after the hand-moved object can miss "
    "the observe window",
    strict=False,
)
def test_an_object_moved_during_an_asynchronous_run_is_replanned(launch, client_node, tmp_path):
    """An object moved after a block: the rest is planned step by step from the table."""
    import json

    from harness import action_goal, spin_until
    from test_system_end_to_end import (
        _assert_at_goal,
        _goal,
        _instance,
        _move_a_placed_object,
        _observer,
        _start_cell,
    )

    from sdar_interfaces.action import Rearrange

    inst, path = _instance("S", 4, 1, tmp_path)
    from sdar_description.cell import load_cell

    limits = load_cell(REPO / "config" / "cell.yaml").tabletop
    _start_cell(launch, path, observe_settle=6.0)  # a window to move an object
    seen = _observer(client_node)
    goal = _goal(inst, tmp_path, asynchronous=True)
    with action_goal(client_node, Rearrange, "/sdar/rearrange", goal) as (handle, feedback):
        observing = Rearrange.Feedback.OBSERVING
        assert spin_while(client_node, lambda: not any(f.phase == observing for f in feedback), 600)
        oid = _move_a_placed_object(client_node, seen, inst, limits)
        result = spin_until(client_node, handle.get_result_async(), 600.0).result
    assert result.status == Rearrange.Result.SUCCEEDED, result.message
    assert "the rest step by step" in result.message
    plan = json.loads((tmp_path / "executed.json").read_text())
    assert any(f"object {oid} is" in note for note in plan["metrics"]["replanned"])
    spin_while(client_node, lambda: True, 1.0)
    _assert_at_goal(inst, seen["latest"])
