"""System test: asynchronous plans executed by the driver shim, each arm on its own driver."""

import math

import numpy as np
import pytest
from harness import NODE_START_TIMEOUT, run_action, spin_while
from helpers import REPO

from sdar_interfaces.action import ExecuteDualArmMotion
from sdar_interfaces.msg import Arrangement, DualArmMotion

pytestmark = pytest.mark.system

EXECUTION_TIMEOUT = 180.0


@pytest.fixture(scope="module")
def m6(tmp_path_factory):
    """M6-s0 (the quick suite's), planned and made asynchronous: one block, arms overlapping."""
    from sdar_description.cell import load_cell
    from sdar_motion_planner.async_schedule import make_asynchronous
    from sdar_motion_planner.tamp import plan_instance
    from sdar_task_planner.generators import generate
    from sdar_task_planner.grasp_constraints import GraspRoom
    from sdar_task_planner.instance_io import save_instance

    cell = load_cell(REPO / "config" / "cell.yaml")
    inst = generate("M", 6, 0, cell.tabletop, room=GraspRoom(cell))
    path = tmp_path_factory.mktemp("m6") / "m6.yaml"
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


def test_shim_runs_an_asynchronous_plan_each_arm_on_its_own(launch, client_node, m6):
    """Every block of the plan through the shim on the simulated drivers: objects at goals."""
    cell, inst, path, doc = m6
    blocks = [b for b in doc["steps"] if b["mode"] == "asynchronous"]
    assert blocks and sum(_overlaps(b) for b in blocks) > 0
    launch("sdar_sim_bridge", "sim_bridge_node", instance_file=str(path), real_time_factor=2.0)
    launch("sdar_ur_driver_shim", "ur_driver_shim_node", use_sim_time=True)
    objects: dict = {}
    client_node.create_subscription(
        Arrangement, "/sdar/objects", lambda m: objects.__setitem__("latest", m), 10
    )
    assert spin_while(client_node, lambda: "latest" not in objects, NODE_START_TIMEOUT)
    from sdar_motion_planner.conversions import block_to_motion

    for block in doc["steps"]:
        assert block["mode"] == "asynchronous", "M6-s0 is expected to run as one block"
        motion = block_to_motion(block, cell.joint_names())
        feedback: list = []
        res = run_action(
            client_node,
            ExecuteDualArmMotion,
            "/sdar/execute_motion",
            ExecuteDualArmMotion.Goal(motion=motion),
            timeout=EXECUTION_TIMEOUT,
            feedback=lambda f, seen=feedback: seen.append(f.feedback),
        )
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


def test_shim_refuses_an_asynchronous_grasp_while_its_arm_moves(launch, client_node, m6):
    from sdar_motion_planner.conversions import block_to_motion

    cell, _, path, doc = m6
    block = doc["steps"][0]
    motion = block_to_motion(block, cell.joint_names())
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
    assert "moves" in res.error_string and e["arm"] in res.error_string
