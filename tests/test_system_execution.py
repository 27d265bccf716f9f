"""System test: the driver shim executes an SDAR-M motion on the simulated UR drivers."""

import math

import pytest
from harness import NODE_START_TIMEOUT, run_action, spin_while
from helpers import REPO, running_example

from sdar_interfaces.action import ExecuteDualArmMotion
from sdar_interfaces.msg import Arrangement

pytestmark = pytest.mark.system

EXECUTION_TIMEOUT = 120.0


def _planned_first_step():
    from sdar_description.cell import load_cell
    from sdar_motion_planner.conversions import motion_to_msg
    from sdar_motion_planner.sdar_m import MotionPlanner
    from sdar_task_planner.sdar_t import ArmState, TaskPlannerOptions, plan_next_step

    cell = load_cell(REPO / "config" / "cell.yaml")
    inst = running_example()
    plan = plan_next_step(
        inst.objects,
        inst.start,
        inst.goal,
        ArmState(),
        ArmState(),
        TaskPlannerOptions(margin=cell.tabletop.clearance),
    )
    result = MotionPlanner(cell, inst.objects).plan_step(plan, inst.start, inst.goal, cell.home_q)
    assert result.trajectory is not None, result.message
    return inst, result, motion_to_msg(result, cell, inst.objects)


def _sim(launch, *, real_time_factor=2.0):
    """The sim bridge with the running example's start arrangement."""
    launch(
        "sdar_sim_bridge",
        "sim_bridge_node",
        instance_file=str(REPO / "config" / "instances" / "running_example.yaml"),
        real_time_factor=real_time_factor,
    )


def _execute(client_node, motion):
    """Run one ExecuteDualArmMotion goal; returns its result and the feedback received."""
    feedback: list = []
    res = run_action(
        client_node,
        ExecuteDualArmMotion,
        "/sdar/execute_motion",
        ExecuteDualArmMotion.Goal(motion=motion),
        timeout=EXECUTION_TIMEOUT,
        feedback=lambda f: feedback.append(f.feedback),
    )
    return res, feedback


def test_shim_executes_a_planned_step_on_the_simulated_drivers(launch, client_node):
    """A whole dual-arm pick-and-place through the shim puts both objects on their goals."""
    _, result, motion = _planned_first_step()
    _sim(launch)
    launch("sdar_ur_driver_shim", "ur_driver_shim_node", use_sim_time=True)
    objects: dict = {}
    client_node.create_subscription(
        Arrangement, "/sdar/objects", lambda m: objects.__setitem__("latest", m), 10
    )
    assert spin_while(client_node, lambda: "latest" not in objects, NODE_START_TIMEOUT)
    res, feedback = _execute(client_node, motion)
    assert res.error_code == ExecuteDualArmMotion.Result.SUCCESSFUL, res.error_string
    assert feedback and max(f.progress for f in feedback) > 0.9
    # Tracking error as the shim sees it (measurement time-aligned): UR-like tolerances.
    assert max(f.max_tracking_error for f in feedback) < 0.05
    spin_while(client_node, lambda: True, 1.0)  # keep observing while things settle
    seen = {o.id: o.pose for o in objects["latest"].objects}
    for option in result.options.values():
        pose, target = seen[option.object_id], option.to_pose
        assert math.hypot(pose.x - target.x, pose.y - target.y) < 0.005
        err = abs((pose.theta - target.theta + math.pi) % (2 * math.pi) - math.pi)
        assert err < math.radians(3.0)


def test_shim_refuses_bad_motions_with_codes(launch, client_node):
    """Wrong joint names, a start far from the arms and a grasp in motion are refused."""
    _, _, motion = _planned_first_step()
    _sim(launch, real_time_factor=1.0)
    launch("sdar_ur_driver_shim", "ur_driver_shim_node", use_sim_time=True)
    bad = ExecuteDualArmMotion.Goal(motion=motion)
    bad.motion.trajectory.joint_names = [
        n.replace("left_", "l_") for n in bad.motion.trajectory.joint_names
    ]
    res = run_action(client_node, ExecuteDualArmMotion, "/sdar/execute_motion", bad, timeout=30.0)
    assert res.error_code == ExecuteDualArmMotion.Result.INVALID_JOINTS
    assert "invalid joints" in res.error_string
    far = ExecuteDualArmMotion.Goal(motion=_planned_first_step()[2])
    for point in far.motion.trajectory.points:
        positions = list(point.positions)
        positions[0] += 0.3
        point.positions = positions
    res = run_action(client_node, ExecuteDualArmMotion, "/sdar/execute_motion", far, timeout=30.0)
    assert res.error_code == ExecuteDualArmMotion.Result.START_STATE_MISMATCH
    assert "left_shoulder_pan_joint" in res.error_string
    moving = ExecuteDualArmMotion.Goal(motion=_planned_first_step()[2])
    points = moving.motion.trajectory.points
    fastest = max(points, key=lambda pt: max(abs(v) for v in pt.velocities))
    moving.motion.gripper_events[1].time_from_start = fastest.time_from_start
    res = run_action(
        client_node, ExecuteDualArmMotion, "/sdar/execute_motion", moving, timeout=30.0
    )
    assert res.error_code == ExecuteDualArmMotion.Result.INVALID_GOAL
    assert "both arms at rest" in res.error_string


def test_cancel_during_execution_stops_both_arms(launch, client_node):
    import numpy as np
    from harness import action_goal, spin_until
    from sensor_msgs.msg import JointState

    _, _, motion = _planned_first_step()
    _sim(launch, real_time_factor=1.0)
    launch("sdar_ur_driver_shim", "ur_driver_shim_node", use_sim_time=True)
    joints: dict = {}
    client_node.create_subscription(
        JointState, "/joint_states", lambda m: joints.__setitem__("latest", m), 10
    )
    assert spin_while(client_node, lambda: "latest" not in joints, NODE_START_TIMEOUT)
    goal = ExecuteDualArmMotion.Goal(motion=motion)
    with action_goal(client_node, ExecuteDualArmMotion, "/sdar/execute_motion", goal) as (
        handle,
        progress,
    ):
        assert spin_while(client_node, lambda: not progress or progress[-1].progress < 0.1, 60.0)
        spin_until(client_node, handle.cancel_goal_async(), 30.0)
        result = spin_until(client_node, handle.get_result_async(), 30.0).result
    assert result.error_code == ExecuteDualArmMotion.Result.CANCELED
    # The arms come to rest (short deceleration), well before the planned motion would end.
    spin_while(client_node, lambda: True, 1.5)
    speed = np.abs(np.array(joints["latest"].velocity[:12]))
    assert speed.max() < 0.05, speed


def test_a_driver_slowed_by_speed_scaling_is_followed(launch, client_node):
    from harness import call_service

    from sdar_interfaces.srv import SetSpeedScaling

    _, _, motion = _planned_first_step()
    _sim(launch)
    launch("sdar_ur_driver_shim", "ur_driver_shim_node", use_sim_time=True)
    for arm in ("left", "right"):
        res = call_service(
            client_node,
            SetSpeedScaling,
            "/sdar/sim/set_speed_scaling",
            SetSpeedScaling.Request(arm=arm, factor=0.5),
            timeout=10.0,
            attempts=3,
        )
        assert res.success, res.message
    res, feedback = _execute(client_node, motion)
    assert res.error_code == ExecuteDualArmMotion.Result.SUCCESSFUL, res.error_string
    assert any(f.left_speed_scaling == pytest.approx(0.5) for f in feedback)
    assert max(f.max_tracking_error for f in feedback) < 0.05


def test_a_driver_that_rejects_or_stops_is_reported(launch, client_node):
    from harness import call_service

    from sdar_interfaces.srv import StepSimulation

    _, _, motion = _planned_first_step()
    _sim(launch)
    # Fault injection: start stamps far in the past, so the driver rejects every
    # trajectory as ending in the past (what a JTC does with a stale stamp).
    stale = launch(
        "sdar_ur_driver_shim",
        "ur_driver_shim_node",
        use_sim_time=True,
        start_delay=-100.0,
        joint_state_timeout=20.0,  # a loaded machine may take a while to show the bridge
    )
    res, _ = _execute(client_node, motion)
    assert res.error_code in (
        ExecuteDualArmMotion.Result.PATH_TOLERANCE_VIOLATED,
        ExecuteDualArmMotion.Result.GOAL_TOLERANCE_VIOLATED,
    ), res.error_string
    assert "the driver did not execute the trajectory" in res.error_string
    stale.stop()
    # A driver that stops publishing mid-motion (here: the simulation paused) fails the
    # goal with NO_JOINT_STATES instead of hanging it.
    launch("sdar_ur_driver_shim", "ur_driver_shim_node", use_sim_time=True)
    from harness import action_goal, spin_until

    goal = ExecuteDualArmMotion.Goal(motion=motion)
    with action_goal(client_node, ExecuteDualArmMotion, "/sdar/execute_motion", goal) as (
        handle,
        progress,
    ):
        assert spin_while(client_node, lambda: not progress or progress[-1].progress < 0.05, 60)
        paused = call_service(
            client_node,
            StepSimulation,
            "/sdar/sim/step",
            StepSimulation.Request(command=StepSimulation.Request.PAUSE),
            timeout=5.0,
            attempts=3,
        )
        assert paused.success
        result = spin_until(client_node, handle.get_result_async(), 30.0).result
    assert result.error_code == ExecuteDualArmMotion.Result.NO_JOINT_STATES, result.error_string
    assert "stopped arriving" in result.error_string
