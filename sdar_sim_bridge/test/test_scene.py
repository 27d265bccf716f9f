"""The mesh simulation: friction grasps with Menagerie's 2F-85, pushes, classified contacts.

Motions here are built like the planner's (top-down TCP poses through the cell's IK,
rest-to-rest Ruckig timing at the cell's limits, 1 s gripper dwells) but without the
planner, so the simulation is tested on its own and quickly.
"""

import math
from pathlib import Path

import numpy as np
import pytest
from sdar_description.cell import load_cell
from sdar_motion_planner.arm_ik import arm_ik, top_down_tcp
from sdar_motion_planner.timing import concatenate, hold, time_polyline
from sdar_sim_bridge.contacts import ContactClass, ContactLog
from sdar_sim_bridge.replay import play_step
from sdar_sim_bridge.scene import SimScene
from sdar_task_planner.arrangement import ObjectSpec, Pose2, Shape, wrap_angle

REPO = Path(__file__).resolve().parents[2]
POSITION_TOL = 0.005  # [m]
ANGLE_TOL = math.radians(3.0)
GRIPPER_DWELL = 1.0  # [s] a gripper dwell (SDAR-M's: the finger travel plus gripper_settle)
LIFT = 0.10  # [m] above the grasp height while carrying, as the planner's lift
BOX = ObjectSpec(0, Shape.BOX, (0.04, 0.05, 0.06))
CYLINDER = ObjectSpec(0, Shape.CYLINDER, (0.045, 0.045, 0.07))


@pytest.fixture(scope="module")
def cell():
    return load_cell(REPO / "config" / "cell.yaml")


def _ik(cell, arm, x, y, z, yaw, seed):
    q, ok = arm_ik(cell, arm, top_down_tcp([x], [y], [z], [yaw]), seed=seed)
    assert ok[0].any(), (arm, x, y, z)
    k = int(np.argmin(np.where(ok[0], np.abs(q[0] - seed).sum(axis=1), np.inf)))
    return q[0, k]


def _timed(cell, waypoints):
    lim = cell.limits
    return time_polyline(
        np.asarray(waypoints),
        max_velocity=np.tile(lim.velocity, 2),
        max_acceleration=np.tile(lim.acceleration, 2),
        max_jerk=np.tile(lim.jerk, 2),
    )


def _grasp_z(cell, spec):
    """TCP height of a grasp: grasp_depth below the top, capped at mid-height."""
    return max(spec.height - cell.grasp_depth, 0.5 * spec.height)


def _closing_yaw(spec, theta):
    """Direction of the finger-closing axis for a grasp across the narrowest side."""
    narrow_y = spec.shape is Shape.BOX and spec.size[1] < spec.size[0]
    return theta + (math.pi / 2 if narrow_y else 0.0)


class _StepBuilder:
    """Builds a plan step (sdar-plan/1 shape) from arm moves and gripper actions.

    Each move is timed rest-to-rest at the cell's limits; an arm not named holds still;
    each gripper action holds both arms for the planner's dwell.
    """

    def __init__(self, cell, q0):
        self.cell, self.q = cell, np.asarray(q0, dtype=float)
        self.parts, self.events, self.moves, self.t = [], [], [], 0.0

    def move(self, **targets):
        new = self.q.copy()
        for arm, q in targets.items():
            k = self.cell.arms.index(arm)
            new[6 * k : 6 * k + 6] = q
        part = _timed(self.cell, [self.q, new])
        self.parts.append(part)
        self.t += part.duration
        self.q = new

    def grip(self, **actions):
        for arm, (action, oid, opening) in actions.items():
            self.events.append(
                {"t": self.t, "arm": arm, "action": action, "object": oid, "opening": opening}
            )
        self.parts.append(hold(self.q, GRIPPER_DWELL, 0.01))
        self.t += GRIPPER_DWELL

    def step(self):
        traj = concatenate(self.parts)
        return {
            "index": 0,
            "moves": self.moves,
            "trajectory": {"t": traj.t.tolist(), "q": traj.q.tolist(), "qd": traj.qd.tolist()},
            "gripper_events": self.events,
        }


def _carry_poses(cell, arm, spec, start, goal, via=None):
    """Joint targets of one arm's carry: pre, grasp, lift, via, over, place."""
    z = _grasp_z(cell, spec)
    y0, y1 = _closing_yaw(spec, start.theta), _closing_yaw(spec, goal.theta)
    q = {"pre": _ik(cell, arm, start.x, start.y, z + 0.08, y0, cell.home)}
    q["grasp"] = _ik(cell, arm, start.x, start.y, z, y0, q["pre"])
    q["lift"] = _ik(cell, arm, start.x, start.y, z + LIFT, y0, q["grasp"])
    mid = via or ((start.x + goal.x) / 2, (start.y + goal.y) / 2)
    q["via"] = _ik(cell, arm, mid[0], mid[1], z + LIFT, 0.5 * (y0 + y1), q["lift"])
    q["over"] = _ik(cell, arm, goal.x, goal.y, z + LIFT, y1, q["via"])
    q["place"] = _ik(cell, arm, goal.x, goal.y, z, y1, q["over"])
    return q


def _openings(cell, spec):
    width = spec.grasp_width
    return width, min(cell.gripper.max_opening, width + 2 * cell.gripper.finger_clearance)


def _carry_step(cell, arm, oid, spec, start, goal):
    """One arm picks an object, lifts it LIFT, carries it and puts it down; the other rests."""
    q = _carry_poses(cell, arm, spec, start, goal)
    width, opening = _openings(cell, spec)
    b = _StepBuilder(cell, np.concatenate([q["pre"] if a == arm else cell.home for a in cell.arms]))
    b.grip(**{arm: ("open", oid, opening)})
    b.move(**{arm: q["grasp"]})
    b.grip(**{arm: ("close", oid, width)})
    for name in ("lift", "via", "over", "place"):
        b.move(**{arm: q[name]})
    b.grip(**{arm: ("open", oid, opening)})
    b.move(**{arm: q["over"]})
    b.moves.append({"arm": arm, "object": oid, "from": start.as_list(), "to": goal.as_list()})
    return b.step()


def _run(cell, objects, start, step):
    sim = SimScene(cell, objects, start, q=step["trajectory"]["q"][0])
    log, slips, heights = ContactLog(), [], {i: 0.0 for i in objects}

    def watch(s):
        for oid, state in s.object_states().items():
            heights[oid] = max(heights[oid], state.z - 0.5 * objects[oid].height)

    error = play_step(sim, step, log=log, slips=slips, on_frame=watch, frame_period=0.05)
    return sim, log, slips, heights, error


def _assert_at(sim, oid, target, tol=POSITION_TOL):
    state = sim.object_states()[oid]
    d = math.hypot(state.pose.x - target.x, state.pose.y - target.y)
    a = abs(wrap_angle(state.pose.theta - target.theta))
    assert d < tol and a < ANGLE_TOL, (oid, d, math.degrees(a))
    assert state.tilt < ANGLE_TOL and state.held_by is None


def test_servos_hold_home_under_gravity(cell):
    sim = SimScene(cell, {}, {})
    sim.step(500)
    assert np.max(np.abs(sim.arm_positions() - cell.home_q)) < 1e-3
    assert sim.arm_contacts() == []
    assert sim.finger_positions() == {"left": 0.0, "right": 0.0}  # open


@pytest.mark.parametrize("arm", ["left", "right"])
@pytest.mark.parametrize("spec", [BOX, CYLINDER], ids=["box", "cylinder"])
def test_pick_and_place_held_by_friction(cell, arm, spec):
    """Lift 0.1 m, carry 0.3 m at the cell's limits, put down: by friction alone."""
    sign = -1.0 if arm == "left" else 1.0
    start, goal = Pose2(0.05 * sign, -0.15, 0.3), Pose2(0.05 * sign, 0.15, -0.2)
    step = _carry_step(cell, arm, 0, spec, start, goal)
    sim, log, slips, heights, error = _run(cell, {0: spec}, {0: start}, step)
    assert error < 0.02  # [rad] UR-like path tolerance
    assert heights[0] > LIFT - 0.01  # it was carried, not dragged
    assert slips and max(slips) < 0.003, slips  # [m] drift in the hand over the carry
    _assert_at(sim, 0, goal)
    assert log.total == 0, log.to_dict()


def test_two_arms_swap_two_boxes(cell):
    """Both pick together; right parks its box aside, left places, then right places."""
    box = (0.04, 0.035, 0.05)
    objects = {0: ObjectSpec(0, Shape.BOX, box), 1: ObjectSpec(1, Shape.BOX, box)}
    start = {0: Pose2(-0.08, 0.0, 0.0), 1: Pose2(0.08, 0.0, 0.0)}
    goal = {0: Pose2(0.08, 0.0, 0.4), 1: Pose2(-0.08, 0.0, -0.4)}
    ql = _carry_poses(cell, "left", objects[0], start[0], goal[0])
    qr = _carry_poses(cell, "right", objects[1], start[1], goal[1])
    park = _ik(cell, "right", 0.16, 0.2, _grasp_z(cell, objects[1]) + LIFT, math.pi / 2, qr["lift"])
    width, opening = _openings(cell, objects[0])
    b = _StepBuilder(cell, np.concatenate([ql["pre"], qr["pre"]]))
    b.grip(left=("open", 0, opening), right=("open", 1, opening))
    b.move(left=ql["grasp"], right=qr["grasp"])
    b.grip(left=("close", 0, width), right=("close", 1, width))
    b.move(left=ql["lift"], right=qr["lift"])
    b.move(right=park)
    for name in ("over", "place"):
        b.move(left=ql[name])
    b.grip(left=("open", 0, opening))
    b.move(left=ql["over"])
    b.move(left=cell.retract)
    for name in ("over", "place"):
        b.move(right=qr[name])
    b.grip(right=("open", 1, opening))
    b.move(right=qr["over"])
    for arm, oid in (("left", 0), ("right", 1)):
        b.moves.append(
            {"arm": arm, "object": oid, "from": start[oid].as_list(), "to": goal[oid].as_list()}
        )
    sim, log, slips, heights, _ = _run(cell, objects, start, b.step())
    for oid, target in goal.items():
        assert heights[oid] > LIFT - 0.01
        _assert_at(sim, oid, target)
    assert max(slips) < 0.003, slips
    assert log.total == 0, log.to_dict()


def test_closing_on_nothing_holds_nothing(cell):
    objects = {0: ObjectSpec(0, Shape.BOX, (0.04, 0.04, 0.05))}
    sim = SimScene(cell, objects, {0: Pose2(0.0, 0.0, 0.0)})
    sim.set_gripper("left", 0.0)
    sim.step(500)
    assert sim.held == {}
    assert sim.finger_positions()["left"] > 0.04  # fully closed
    assert abs(sim.pad_openings()["left"]) < 0.005


def test_opening_commands_reach_their_opening(cell):
    sim = SimScene(cell, {}, {})
    for opening in (0.07, 0.04, 0.02):
        sim.set_gripper("right", opening)
        sim.step(500)
        assert abs(sim.pad_openings()["right"] - opening) < 0.002
        travel = 0.5 * (cell.gripper.max_opening - opening)
        assert abs(sim.finger_positions()["right"] - travel) < 0.001


def test_headless_rendering_from_named_cameras(cell):
    sim = SimScene(cell, {0: BOX}, {0: Pose2(0.0, 0.0, 0.0)})
    try:
        top = sim.render("top", 320, 240)
        overview = sim.render("overview", 640, 480)
    finally:
        sim.close()
    assert top.shape == (240, 320, 3) and overview.shape == (480, 640, 3)
    assert top.std() > 5 and overview.std() > 5  # a scene, not a blank frame


def _drive(sim, q_target, seconds, log=None):
    q0 = sim.arm_positions()
    steps = int(seconds / sim.model.opt.timestep)
    for k in range(steps):
        sim.set_arm_targets(q0 + (q_target - q0) * min(1.0, (k + 1) / (0.7 * steps)))
        sim.step()
        if log is not None:
            log.add(sim.time, sim.contacts())


def test_an_arm_driven_into_the_table_is_stopped_and_reported(cell):
    sim = SimScene(cell, {}, {})
    target = cell.home_q.copy()
    target[1] = 0.6  # shoulder lift far below horizontal: the arm would go through the table
    log = ContactLog()
    _drive(sim, target, 2.0, log)
    assert log.classes[ContactClass.ARM_TABLE].count > 0, log.to_dict()
    assert any("table" in pair for pair in sim.arm_contacts())
    assert sim.arm_positions()[1] < 0.45  # it did not pass through


def test_arms_driven_into_each_other_are_reported_arm_arm(cell):
    sim = SimScene(cell, {}, {})
    left = _ik(cell, "left", 0.0, 0.0, 0.25, math.pi / 2, cell.home)
    right = _ik(cell, "right", 0.0, 0.0, 0.25, math.pi / 2, cell.home)
    log = ContactLog()
    _drive(sim, np.concatenate([left, right]), 2.0, log)
    arm_arm = log.classes[ContactClass.ARM_ARM]
    assert arm_arm.count > 0 and arm_arm.deepest > 0.0, log.to_dict()
    assert log.classes[ContactClass.ARM_TABLE].count == 0


def test_a_gripper_lowered_onto_an_object_is_reported_arm_object(cell):
    sim = SimScene(cell, {0: BOX}, {0: Pose2(0.0, 0.0, 0.0)})
    above = _ik(cell, "left", 0.0, 0.0, 0.20, 0.0, cell.home)
    into = _ik(cell, "left", 0.0, 0.0, 0.04, 0.0, above)  # closed pads onto the box's top
    sim.set_gripper("left", 0.0)
    _drive(sim, np.concatenate([above, cell.home]), 1.5)
    log = ContactLog()
    _drive(sim, np.concatenate([into, cell.home]), 1.5, log)
    summary = log.classes[ContactClass.ARM_OBJECT]
    assert summary.count > 0 and any("object_0" in p for p in summary.pairs), log.to_dict()


def test_objects_that_are_not_held_can_be_pushed(cell):
    box = ObjectSpec(0, Shape.BOX, (0.04, 0.04, 0.06))
    sim = SimScene(cell, {0: box}, {0: Pose2(0.0, 0.0, 0.0)})
    # Sweep the closed gripper through the box at 3 cm height, from y = -0.1 to +0.1.
    a = _ik(cell, "left", 0.0, -0.1, 0.03, 0.0, cell.home)
    b = _ik(cell, "left", 0.0, 0.1, 0.03, 0.0, a)
    sim.set_gripper("left", 0.0)
    log = ContactLog()
    _drive(sim, np.concatenate([a, cell.home]), 2.0, log)
    _drive(sim, np.concatenate([b, cell.home]), 2.0, log)
    state = sim.object_states()[0]
    assert state.held_by is None
    assert math.hypot(state.pose.x, state.pose.y) > 0.02 or state.tilt > 0.3  # it moved
    assert log.classes[ContactClass.ARM_OBJECT].count > 0


def test_an_object_moved_by_hand_rests_where_it_was_put(cell):
    box = ObjectSpec(0, Shape.BOX, (0.04, 0.03, 0.05))
    sim = SimScene(cell, {0: box}, {0: Pose2(0.0, 0.0, 0.0)})
    sim.step(100)
    t = sim.time
    sim.move_object(0, Pose2(0.1, -0.05, 0.7))
    sim.step(250)
    _assert_at(sim, 0, Pose2(0.1, -0.05, 0.7))
    assert sim.time > t  # time goes on: nothing was reset
    with pytest.raises(ValueError, match="unknown object id 5"):
        sim.move_object(5, Pose2(0.0, 0.0, 0.0))
