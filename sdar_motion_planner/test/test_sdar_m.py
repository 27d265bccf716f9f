import copy
import json
from pathlib import Path

import numpy as np
import pytest
from sdar_motion_planner.grasps import fingers_clear, sample_grasps
from sdar_motion_planner.sdar_m import MotionPlanner, StepStatus
from sdar_motion_planner.tamp import plan_instance
from sdar_motion_planner.timing import time_polyline
from sdar_motion_planner.validate import PlanViolation, validate_plan
from sdar_task_planner.arrangement import ObjectSpec, Pose2, Shape
from sdar_task_planner.generators import generate
from sdar_task_planner.grasp_constraints import GraspRoom
from sdar_task_planner.instance_io import load_instance
from sdar_task_planner.sdar_t import ArmState, TaskPlannerOptions, plan_next_step

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def example_plan(cell):
    inst = load_instance(REPO / "config" / "instances" / "running_example.yaml", cell.tabletop)
    result = plan_instance(inst, cell, seed=0)
    return inst, json.loads(json.dumps(result.document(inst, cell))), result


def test_grasps_top_down_first_then_tilted(cell):
    box = ObjectSpec(0, Shape.BOX, (0.04, 0.03, 0.05))
    grasps = sample_grasps(cell, box, approach_angles=(0.0, 0.3))
    assert [g.approach_angle for g in grasps[:4]] == [0.0] * 4
    assert {round(g.width, 3) for g in grasps} == {0.04, 0.03}
    assert grasps[-1].approach_angle == 0.3
    too_wide = ObjectSpec(1, Shape.BOX, (0.08, 0.03, 0.05))
    assert {round(g.width, 3) for g in sample_grasps(cell, too_wide)} == {0.03}
    cyl = ObjectSpec(2, Shape.CYLINDER, (0.04, 0.04, 0.06))
    assert len(sample_grasps(cell, cyl, approach_angles=(0.0,), cylinder_yaws=8)) == 8


def test_finger_clearance_against_a_neighbour(cell):
    a = ObjectSpec(0, Shape.BOX, (0.04, 0.04, 0.05))
    b = ObjectSpec(1, Shape.BOX, (0.04, 0.04, 0.05))
    grasp = sample_grasps(cell, a, approach_angles=(0.0,))[0]  # closes along object x
    objects = {0: a, 1: b}
    # A neighbour 5 cm away along the closing axis leaves no room for a finger pad.
    assert not fingers_clear(
        cell, grasp, a, Pose2(0, 0, 0), objects=objects, neighbours={1: Pose2(0.05, 0.0, 0.0)}
    )
    # Along the other axis it does not matter.
    assert fingers_clear(
        cell, grasp, a, Pose2(0, 0, 0), objects=objects, neighbours={1: Pose2(0.0, 0.05, 0.0)}
    )


def test_ruckig_timing_respects_limits_and_ends_at_rest(cell):
    w = np.stack([cell.home_q, cell.retract_q, cell.home_q + 0.3])
    lim = cell.limits
    traj = time_polyline(
        w,
        max_velocity=np.tile(lim.velocity, 2),
        max_acceleration=np.tile(lim.acceleration, 2),
        max_jerk=np.tile(lim.jerk, 2),
        dt=0.01,
    )
    assert np.all(np.diff(traj.t) > 0)
    assert np.all(np.abs(traj.qd) <= np.tile(lim.velocity, 2) + 1e-9)
    assert np.all(np.abs(traj.qdd) <= np.tile(lim.acceleration, 2) + 1e-9)
    np.testing.assert_allclose(traj.q[-1], w[-1], atol=1e-9)
    np.testing.assert_allclose(traj.qd[-1], 0.0, atol=1e-9)
    # Phase synchronisation keeps every sample on the straight segment between waypoints.
    first = traj.q[traj.t <= traj.t[len(traj.t) // 4]]
    moving = np.abs(w[1] - w[0]) > 1e-6
    s = (first - w[0])[:, moving] / (w[1] - w[0])[moving]
    assert np.allclose(s, s[:, :1], atol=1e-6)


def test_running_example_plans_and_validates(example_plan):
    inst, doc, result = example_plan
    assert result.success, result.message
    assert doc["metrics"]["steps"] == doc["metrics"]["step_lower_bound"] == 5
    assert doc["metrics"]["buffer_actions"] == 1
    assert all(s["mode"] in ("synchronous", "untangled", "sequential") for s in doc["steps"])
    validate_plan(inst, doc, _cell_of(doc))
    for oid, pose in result.final.items():
        assert pose.close_to(inst.goal[oid], position_tol=1e-9, angle_tol=1e-9)


def _cell_of(doc):
    from sdar_description.cell import load_cell

    return load_cell(REPO / "config" / "cell.yaml")


@pytest.mark.parametrize("tamper", ["target", "collision", "speed", "missing_open", "jump"])
def test_validator_rejects_tampered_plans(example_plan, cell, tamper):
    inst, doc, _ = example_plan
    bad = copy.deepcopy(doc)
    step = bad["steps"][1]
    traj = step["trajectory"]
    if tamper == "target":
        step["moves"][0]["to"][0] += 0.01
        expected = "not at the move's target"
    elif tamper == "collision":
        # Drive the left arm's shoulder lift towards the table for the whole step.
        for q in traj["q"]:
            q[1] = 0.0
            q[2] = 0.0
        traj["qd"] = [[0.0] * 12 for _ in traj["q"]]
        traj["qdd"] = [[0.0] * 12 for _ in traj["q"]]
        expected = "collision|not start where|not on object"
    elif tamper == "speed":
        traj["qd"][len(traj["qd"]) // 2][3] = 10.0
        expected = "velocity"
    elif tamper == "missing_open":
        step["gripper_events"] = [e for e in step["gripper_events"] if e["action"] != "open"]
        expected = "still held"
    else:
        traj["q"][len(traj["q"]) // 2][0] += 0.5
        expected = "jump"
    with pytest.raises(PlanViolation, match=expected):
        validate_plan(inst, bad, cell)


def test_start_in_collision_and_bad_joint_state_are_typed_failures(cell):
    inst = generate("S", 6, 0, cell.tabletop)
    planner = MotionPlanner(cell, inst.objects)
    plan = plan_next_step(
        inst.objects,
        inst.start,
        inst.goal,
        ArmState(),
        ArmState(),
        TaskPlannerOptions(margin=cell.tabletop.clearance),
    )
    q = cell.home_q.copy()
    q[1] = q[2] = 0.0  # upper arm and forearm flat on the table
    res = planner.plan_step(plan, inst.start, inst.goal, q)
    assert res.status is StepStatus.START_IN_COLLISION and "collision" in res.message
    res = planner.plan_step(plan, inst.start, inst.goal, np.full(12, np.nan))
    assert res.status is StepStatus.INVALID_REQUEST


def test_unreachable_goal_names_the_object(cell):
    box = ObjectSpec(0, Shape.BOX, (0.04, 0.04, 0.05))
    planner = MotionPlanner(cell, {0: box})
    # 1.4 m from both bases: beyond any grasp the UR5e can reach, even tilted.
    start, goal = {0: Pose2(0.0, 0.0, 0.0)}, {0: Pose2(0.0, 1.3, 0.0)}
    plan = plan_next_step({0: box}, start, goal, ArmState(), ArmState())
    res = planner.plan_step(plan, start, goal, cell.home_q)
    assert res.status is StepStatus.NO_FEASIBLE_GRASP
    assert "object 0 unreachable" in res.message


def test_swap_across_the_table_is_held_in_both_hands(cell):
    """Two objects trading places across the table, their paths crossing: the arms cannot
    place at the same time, but both pick together and place one after the other, so the
    swap still takes one step and two actions, no buffer."""
    from sdar_task_planner.arrangement import Instance

    objects = {
        0: ObjectSpec(0, Shape.BOX, (0.04, 0.05, 0.06)),
        1: ObjectSpec(1, Shape.CYLINDER, (0.044, 0.044, 0.05)),
    }
    a, b = Pose2(-0.17, -0.04, 0.0), Pose2(0.17, -0.12, 0.0)
    inst = Instance("swap", "test", objects, {0: a, 1: b}, {0: b, 1: a})
    result = plan_instance(inst, cell, seed=0)
    assert result.success, result.message
    doc = json.loads(json.dumps(result.document(inst, cell)))
    validate_plan(inst, doc, cell)
    assert doc["metrics"]["steps"] == 1 and doc["metrics"]["actions"] == 2
    assert doc["metrics"]["buffer_actions"] == 0
    (step,) = doc["steps"]
    assert step["mode"] == "sequential"
    events = step["gripper_events"]
    closes = [e for e in events if e["action"] == "close"]
    opens = [e for e in events if e["action"] == "open" and e["t"] > 0]
    assert len(closes) == 2 and closes[0]["t"] == closes[1]["t"]  # picked together
    assert len(opens) == 2 and opens[0]["t"] < opens[1]["t"]  # placed one at a time
    for oid, pose in result.final.items():
        assert pose.close_to(inst.goal[oid], position_tol=1e-9, angle_tol=1e-9)


@pytest.mark.timeout(900)  # a whole 12-object plan on the real cell (minutes on a loaded CI)
def test_pre_shaping_is_checked_for_each_gripper_alone(cell):
    """M12-s1 ends a step with the two grippers side by side; the next step's pre-shape
    widens one while the other still has its old opening — the checker tries that mix,
    so the planner must (it pre-shapes on arrival above the objects instead)."""
    inst = generate("M", 12, 1, cell.tabletop)
    result = plan_instance(inst, cell, seed=1)
    assert result.success, result.message
    validate_plan(inst, json.loads(json.dumps(result.document(inst, cell))), cell)


def test_the_checker_closes_the_fingers_on_the_grasp_width(cell):
    """R6-s1 holds a 32 x 42 mm box across its 42 mm side beside the other gripper. The
    checker closed held fingers to the object's narrowest side (32 mm), where the 2F-85's
    finger tips reach the other gripper: it rejected a plan whose real fingers stop on the
    box at 42 mm, the opening of the plan's close event."""
    inst = generate("R", 6, 1, cell.tabletop, room=GraspRoom(cell))
    result = plan_instance(inst, cell, seed=1)
    assert result.success, result.message
    doc = json.loads(json.dumps(result.document(inst, cell)))
    closes = [e for s in doc["steps"] for e in s["gripper_events"] if e["action"] == "close"]
    wide = [e for e in closes if e["opening"] > inst.objects[e["object"]].grasp_width + 1e-6]
    assert wide, "the plan no longer holds an object across a side wider than its narrowest"
    validate_plan(inst, doc, cell)


def test_a_wider_buffer_draw_finds_a_pose_that_keeps_the_order_where_the_nearest_do_not(cell):
    from sdar_motion_planner.motion_types import MotionOptions
    from sdar_task_planner.accounting import candidate_key
    from sdar_task_planner.generators import GeneratorOptions
    from sdar_task_planner.grasp_constraints import GraspRoom
    from sdar_task_planner.order_following import buffer_keeps_order
    from sdar_task_planner.order_model import OrderModel
    from sdar_task_planner.order_search import search_order
    from sdar_task_planner.sdar_t import (
        ArmTask,
        dependency_graph,
        order_from_moves,
        single_candidates,
    )

    # R20-s3 packed: the searched order first puts object 12 in a buffer. With one buffer
    # candidate SDAR-M draws the 3 poses nearest its goal; none leaves the rest of the
    # order legal, a pose of the wider draw does.
    room = GraspRoom(cell)
    packed = GeneratorOptions(density=1.0, packed=True, jitter=0.0)
    inst = generate("R", 20, 3, cell.tabletop, packed, room=room)
    opts = TaskPlannerOptions(margin=cell.tabletop.clearance, grasp_room=room)
    graph = dependency_graph(inst.objects, inst.start, inst.goal, opts)
    model = OrderModel(
        room, inst.objects, inst.start, inst.goal, done=graph.done, footprint=graph.successors
    )
    order, _ = search_order(model)
    assert (order[0].object_id, order[0].to_buffer) == (12, True)
    state = order_from_moves(inst.objects, inst.start, inst.goal, order, opts)
    candidate = single_candidates(ArmTask.move(12, to_buffer=True), inst.start, inst.goal)[0]
    planner = MotionPlanner(cell, inst.objects, MotionOptions(buffer_candidates=1), seed=0)
    planner.order, planner.keeping, planner.buffers = (
        state,
        frozenset({candidate_key(candidate)}),
        {},
    )
    remaining = {i: p for i, p in inst.start.items() if i != 12}
    found = planner._buffer_targets(candidate, 12, inst.start, inst.goal, remaining, inst.goal, ())
    assert found is not None
    nearest, keep = found
    assert len(nearest) == 3 and len(keep) == 1 and keep[0] not in nearest
    step = [(12, True)]
    assert not any(buffer_keeps_order(room, inst.objects, state, step, 12, p) for p in nearest)
    assert buffer_keeps_order(room, inst.objects, state, step, 12, keep[0])
    # The pose is free: no other object's footprint, and the table's limits.
    from sdar_task_planner.geometry import footprints_conflict, outside_distance

    spec = inst.objects[12]
    assert outside_distance(spec, keep[0], cell.tabletop.x_range, cell.tabletop.y_range) <= 0
    assert not any(
        footprints_conflict(spec, keep[0], inst.objects[j], p, margin=cell.tabletop.clearance)
        for j, p in remaining.items()
    )
