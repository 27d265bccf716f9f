"""End to end: Rearrange EXECUTE with every node as its own process and the sim bridge.

sim_bridge_node (MuJoCo, UR-driver topics) + ur_driver_shim_node + motion_planner_node
+ task_planner_node; one Rearrange goal; final object poses read back from the
simulation on /sdar/objects.
"""

from __future__ import annotations

import math

import pytest
from harness import NODE_START_TIMEOUT, run_action, spin_while
from helpers import REPO

from sdar_interfaces.action import Rearrange
from sdar_interfaces.msg import Arrangement

pytestmark = pytest.mark.system

POSITION_TOL = 0.01  # [m] the task planner's default execution tolerance
ANGLE_TOL = 0.05  # [rad]
# /joint_states and /clock [Hz, sim]: four Python nodes on two cores at 1.5x real time
# keep up with 125 Hz; the monitoring runs at 50 Hz.
STATE_RATE = 125.0


def _instance(category: str, n: int, seed: int, tmp_path):
    from sdar_description.cell import load_cell
    from sdar_task_planner.generators import generate
    from sdar_task_planner.instance_io import save_instance

    cell = load_cell(REPO / "config" / "cell.yaml")
    inst = generate(category, n, seed, cell.tabletop)
    path = tmp_path / f"{inst.name}.yaml"
    save_instance(inst, path)
    return inst, path


def _start_cell(launch, instance_file, *, real_time_factor=1.5, **task_planner_params):
    """The four nodes: sim bridge, shim, motion planner, task planner (with its params).

    A step on the real cell can take tens of seconds to plan on a loaded machine: the task
    planner waits up to two minutes for it unless a test says otherwise.
    """
    task_planner_params.setdefault("service_timeout", 120.0)
    launch(
        "sdar_sim_bridge",
        "sim_bridge_node",
        instance_file=str(instance_file),
        real_time_factor=real_time_factor,
        state_rate=STATE_RATE,
    )
    # On a loaded machine the simulation lags its trajectories by more than a real
    # controller does, and a trajectory takes longer to reach it: these tests are about
    # the closed loop (the shim's tracking and timing have their own tests in
    # test_system_execution.py), so the shim stamps trajectories 1.5 s ahead and allows
    # 0.3 rad of lag.
    launch(
        "sdar_ur_driver_shim",
        "ur_driver_shim_node",
        use_sim_time=True,
        path_tolerance=0.3,
        start_delay=1.5,
    )
    planner = launch("sdar_motion_planner", "motion_planner_node")
    tasks = launch(
        "sdar_task_planner", "task_planner_node", use_sim_time=True, **task_planner_params
    )
    return planner, tasks


def _observer(client_node):
    seen: dict = {}
    client_node.create_subscription(
        Arrangement, "/sdar/objects", lambda m: seen.__setitem__("latest", m), 10
    )
    assert spin_while(client_node, lambda: "latest" not in seen, NODE_START_TIMEOUT)
    return seen


def _goal(inst, tmp_path, **fields):
    from sdar_task_planner.conversions import arrangement_to_msg

    return Rearrange.Goal(
        goal=arrangement_to_msg(inst.objects, inst.goal),
        mode=Rearrange.Goal.EXECUTE,
        allow_fallbacks=True,
        plan_file=str(tmp_path / "executed.json"),
        **fields,
    )


def _assert_at_goal(inst, arrangement):
    seen = {o.id: o.pose for o in arrangement.objects}
    assert set(seen) == set(inst.goal)
    for oid, target in inst.goal.items():
        pose = seen[oid]
        dist = math.hypot(pose.x - target.x, pose.y - target.y)
        angle = abs((pose.theta - target.theta + math.pi) % (2 * math.pi) - math.pi)
        assert dist < POSITION_TOL, f"object {oid} is {dist * 1000:.1f} mm from its goal"
        assert angle < ANGLE_TOL, f"object {oid} is {math.degrees(angle):.1f} deg off"


@pytest.mark.parametrize(
    ("category", "n", "seed"),
    [
        ("S", 4, 1),
        ("D", 4, 1),  # a 2-cycle: an object seen off its goal here is placed again
        ("M", 6, 1),
    ],
)
def test_rearrange_executes_in_simulation(category, n, seed, launch, client_node, tmp_path):
    import json

    inst, path = _instance(category, n, seed, tmp_path)
    _start_cell(launch, path)
    seen = _observer(client_node)
    phases = []
    result = run_action(
        client_node,
        Rearrange,
        "/sdar/rearrange",
        _goal(inst, tmp_path),
        timeout=600.0,
        feedback=lambda f: phases.append(f.feedback.phase),
    )
    assert result.status == Rearrange.Result.SUCCEEDED, result.message
    assert Rearrange.Feedback.EXECUTING in phases and Rearrange.Feedback.OBSERVING in phases
    assert result.metrics.execution_time_s > 0
    assert result.metrics.actions >= result.metrics.action_lower_bound
    spin_while(client_node, lambda: True, 1.0)  # a fresh observation after everything settled
    _assert_at_goal(inst, seen["latest"])
    _assert_at_goal(inst, result.final_arrangement)
    plan = json.loads((tmp_path / "executed.json").read_text())
    assert plan["format"] == "sdar-plan/1" and plan["success"] is True
    assert len(plan["steps"]) == result.metrics.steps
    assert all("execution" in step for step in plan["steps"])
    # Executed without a deviation, the run is the plan PLAN_ONLY and `sdar plan` make for
    # the same table: the arms stopped within execution_joint_tolerance of each plan's end,
    # and the table's sub-millimetre noise asks SDAR-M the same question (which it answers
    # with nearly the same timing: a D4-s1 step took 8.21 s run, 8.18 s planned).
    if not any("replanned" in step["execution"] for step in plan["steps"]):
        from sdar_description.cell import load_cell
        from sdar_motion_planner.tamp import plan_instance

        preview = plan_instance(inst, load_cell(REPO / "config" / "cell.yaml"))
        assert len(preview.steps) == len(plan["steps"])
        for ran, step in zip(plan["steps"], (s.to_dict() for s in preview.steps), strict=True):
            assert _moves(ran) == _moves(step) and ran["mode"] == step["mode"]
            a, b = ran["trajectory"], step["trajectory"]
            assert abs(a["t"][-1] - b["t"][-1]) < 0.02 * b["t"][-1]
            assert max(abs(u - v) for u, v in zip(a["q"][-1], b["q"][-1], strict=True)) < 1e-3


def _moves(step: dict) -> list:
    """Which arm moves which object where, to the millimetre and milliradian."""
    return [(m["arm"], m["object"], [round(v, 3) for v in m["to"]]) for m in step["moves"]]


def test_swap_held_in_both_hands_executes_in_simulation(launch, client_node, tmp_path):
    """Two objects trading places across the table: picked together, placed one at a time."""
    import json

    from sdar_task_planner.arrangement import Instance, ObjectSpec, Pose2, Shape
    from sdar_task_planner.instance_io import save_instance

    objects = {
        0: ObjectSpec(0, Shape.BOX, (0.04, 0.05, 0.06)),
        1: ObjectSpec(1, Shape.CYLINDER, (0.044, 0.044, 0.05)),
    }
    a, b = Pose2(-0.17, -0.04, 0.0), Pose2(0.17, -0.12, 0.0)
    inst = Instance("swap", "test", objects, {0: a, 1: b}, {0: b, 1: a})
    path = tmp_path / "swap.yaml"
    save_instance(inst, path)
    _start_cell(launch, path)
    seen = _observer(client_node)
    result = run_action(
        client_node, Rearrange, "/sdar/rearrange", _goal(inst, tmp_path), timeout=300.0
    )
    assert result.status == Rearrange.Result.SUCCEEDED, result.message
    assert (result.metrics.steps, result.metrics.actions) == (1, 2)
    spin_while(client_node, lambda: True, 1.0)
    _assert_at_goal(inst, seen["latest"])
    (step,) = json.loads((tmp_path / "executed.json").read_text())["steps"]
    closes = [e["t"] for e in step["gripper_events"] if e["action"] == "close"]
    opens = [e["t"] for e in step["gripper_events"] if e["action"] == "open" and e["t"] > 0]
    assert len(closes) == 2 and closes[0] == closes[1]
    assert len(opens) == 2 and opens[0] < opens[1]


def test_bad_goals_and_a_dead_motion_planner_during_execution(launch, client_node, tmp_path):
    """Bad goals are refused with messages; a planner killed mid-run fails the goal, no hang.

    After a restart of the motion planner, a new goal finishes the job from the table.
    """
    import time

    from harness import action_goal, set_parameters, spin_until

    from sdar_interfaces.srv import PlanMotion

    inst, path = _instance("S", 4, 1, tmp_path)
    planner, _ = _start_cell(launch, path, service_timeout=5.0)
    seen = _observer(client_node)

    unknown = _goal(inst, tmp_path)
    unknown.goal.objects[0].id = 99
    overlapping = _goal(inst, tmp_path)
    overlapping.goal.objects[1].pose = overlapping.goal.objects[0].pose
    with_start = _goal(inst, tmp_path)
    with_start.start = seen["latest"]
    for bad, expected in (
        (unknown, "99"),
        (overlapping, "overlap"),
        (with_start, "leave start empty"),
    ):
        result = run_action(client_node, Rearrange, "/sdar/rearrange", bad, timeout=60.0)
        assert result.status == Rearrange.Result.INVALID_GOAL
        assert expected in result.message, result.message

    with action_goal(client_node, Rearrange, "/sdar/rearrange", _goal(inst, tmp_path)) as (
        handle,
        phases,
    ):
        executing = Rearrange.Feedback.EXECUTING
        assert spin_while(client_node, lambda: not any(f.phase == executing for f in phases), 120)
        planner.kill()
        t0 = time.monotonic()
        result = spin_until(client_node, handle.get_result_async(), 120.0).result
    assert result.status == Rearrange.Result.SERVICE_UNAVAILABLE, result.message
    assert "motion_planner_node" in result.message
    assert time.monotonic() - t0 < 60.0
    assert result.metrics.steps == 1  # the step under way was executed to its end

    launch("sdar_motion_planner", "motion_planner_node")
    probe = client_node.create_client(PlanMotion, "/sdar/plan_motion")
    assert probe.wait_for_service(timeout_sec=NODE_START_TIMEOUT)
    client_node.destroy_client(probe)
    # The short timeout made the dead planner quick to detect; a step may take longer.
    (applied,) = set_parameters(client_node, "/task_planner", {"service_timeout": 120.0})
    assert applied.successful, applied.reason
    result = run_action(
        client_node, Rearrange, "/sdar/rearrange", _goal(inst, tmp_path), timeout=600.0
    )
    assert result.status == Rearrange.Result.SUCCEEDED, result.message
    spin_while(client_node, lambda: True, 1.0)
    _assert_at_goal(inst, seen["latest"])


def test_cancel_during_execution_stops_the_arms(launch, client_node, tmp_path):
    import numpy as np
    from harness import action_goal, spin_until
    from sensor_msgs.msg import JointState

    inst, path = _instance("S", 4, 1, tmp_path)
    _start_cell(launch, path)
    _observer(client_node)
    joints: dict = {}
    client_node.create_subscription(
        JointState, "/joint_states", lambda m: joints.__setitem__("latest", m), 10
    )
    with action_goal(client_node, Rearrange, "/sdar/rearrange", _goal(inst, tmp_path)) as (
        handle,
        progress,
    ):
        executing = Rearrange.Feedback.EXECUTING
        assert spin_while(client_node, lambda: not any(f.phase == executing for f in progress), 120)
        spin_while(client_node, lambda: True, 1.0)  # well into the motion
        spin_until(client_node, handle.cancel_goal_async(), 30.0)
        result = spin_until(client_node, handle.get_result_async(), 60.0).result
    assert result.status == Rearrange.Result.CANCELED, result.message
    assert "during the execution of step 0" in result.message
    spin_while(client_node, lambda: True, 1.5)
    speed = np.abs(np.array(joints["latest"].velocity[:12]))
    assert speed.max() < 0.05, speed


@pytest.mark.xfail(
    reason="timing under two test workers: passes alone, but on a loaded run the observation "
    "after the hand-moved object can miss the 10 s observe window or the node start-up "
    "(issue 15 note)",
    strict=False,
)
def test_an_object_moved_during_the_run_is_replanned_from_the_table(launch, client_node, tmp_path):
    """Someone moves an object the robot just placed: the next steps start from the table."""
    import json

    from harness import action_goal, spin_until
    from sdar_description.cell import load_cell

    inst, path = _instance("S", 4, 1, tmp_path)
    limits = load_cell(REPO / "config" / "cell.yaml").tabletop
    # A long settle time leaves the test a window to move an object before the planner
    # looks at the table after step 0.
    _start_cell(launch, path, observe_settle=6.0)
    seen = _observer(client_node)
    with action_goal(client_node, Rearrange, "/sdar/rearrange", _goal(inst, tmp_path)) as (
        handle,
        feedback,
    ):
        observing = Rearrange.Feedback.OBSERVING
        assert spin_while(client_node, lambda: not any(f.phase == observing for f in feedback), 300)
        oid = _move_a_placed_object(client_node, seen, inst, limits)
        result = spin_until(client_node, handle.get_result_async(), 600.0).result
    assert result.status == Rearrange.Result.SUCCEEDED, result.message
    plan = json.loads((tmp_path / "executed.json").read_text())
    assert any(f"object {oid} is" in note for note in plan["metrics"]["replanned"])
    spin_while(client_node, lambda: True, 1.0)
    _assert_at_goal(inst, seen["latest"])


def _move_a_placed_object(client_node, seen, inst, limits) -> int:
    """Move an object the robot has placed at its goal 3-4 cm aside, in the simulation."""
    from harness import call_service
    from sdar_task_planner.arrangement import Pose2
    from sdar_task_planner.conversions import arrangement_from_msg, arrangement_to_msg
    from sdar_task_planner.feasibility import InfeasibleError, check_arrangement

    from sdar_interfaces.srv import LoadArrangement

    _, table = arrangement_from_msg(seen["latest"], name="table")
    placed = [
        i
        for i, p in table.items()
        if p.close_to(inst.goal[i], position_tol=0.01, angle_tol=0.05)
        and not inst.start[i].close_to(inst.goal[i], position_tol=0.01, angle_tol=0.05)
    ]
    assert placed, "no object placed at its goal yet"
    oid = placed[0]
    moved = {}
    for dx, dy in ((0.03, 0), (-0.03, 0), (0, 0.03), (0, -0.03), (0.04, 0.04)):
        p = table[oid]
        trial = dict(table)
        trial[oid] = Pose2(p.x + dx, p.y + dy, p.theta)
        try:
            check_arrangement(inst.objects, trial, limits)
        except InfeasibleError:
            continue
        moved[oid] = trial[oid]
        break
    assert moved, f"no free spot next to object {oid}"
    res = call_service(
        client_node,
        LoadArrangement,
        "/sdar/sim/move_objects",
        LoadArrangement.Request(arrangement=arrangement_to_msg(inst.objects, moved)),
        timeout=1.0,  # well inside the planner's observe_settle window
        attempts=3,
    )
    assert res.success, res.message
    return oid
