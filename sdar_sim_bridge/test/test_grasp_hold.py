"""A held object must not creep along the pads while a turning arm carries it.

MuJoCo's friction is a velocity constraint with no memory of position, and the
acceleration its solver sees leaves out the velocity-product (centripetal, Coriolis)
part of the pads' motion. Swung about the shoulder, a box held with ~37 N of grip (a
hundred times its inertial load) slid along the pads at a rate proportional to that
acceleration and to the step: not friction-limited slip, a discretisation error. The
model keeps the pads' friction reference at its stiffest (2 steps, as Menagerie's
pads at MuJoCo's default step) with a finer step; these tests pin the mechanism (the
drift halves with the step) and the bound the cell's model keeps.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from sdar_description.cell import load_cell
from sdar_description.mjcf import TIMESTEP, gripper_prefix
from sdar_motion_planner.arm_ik import arm_ik, top_down_tcp
from sdar_motion_planner.timing import concatenate, hold, time_polyline
from sdar_sim_bridge.replay import play_step
from sdar_sim_bridge.scene import SimScene
from sdar_task_planner.arrangement import ObjectSpec, Pose2, Shape

REPO = Path(__file__).resolve().parents[2]
BOX = ObjectSpec(0, Shape.BOX, (0.04, 0.05, 0.06))
ARM = "left"
START = Pose2(-0.05, -0.15, 0.3)
DWELL = 1.0  # [s] gripper dwell (longer than SDAR-M's: the finger travel plus gripper_settle)
LIFT = 0.10  # [m]
SWING = 1.6  # [rad] of shoulder pan, out and back at the cell's limits


@pytest.fixture(scope="module")
def cell():
    return load_cell(REPO / "config" / "cell.yaml")


def _ik(cell, x, y, z, yaw, seed):
    q, ok = arm_ik(cell, ARM, top_down_tcp([x], [y], [z], [yaw]), seed=seed)
    assert ok[0].any()
    k = int(np.argmin(np.where(ok[0], np.abs(q[0] - seed).sum(axis=1), np.inf)))
    return q[0, k]


def _swing_step(cell):
    """Grasp the box across its 40 mm side, lift it, pan the shoulder out and back, open."""
    z = max(BOX.height - cell.grasp_depth, 0.5 * BOX.height)
    lim = cell.limits

    def full(q_arm):
        return np.concatenate([q_arm if a == ARM else cell.home for a in cell.arms])

    pre = _ik(cell, START.x, START.y, z + 0.08, START.theta, cell.home)
    grasp = _ik(cell, START.x, START.y, z, START.theta, pre)
    lift = _ik(cell, START.x, START.y, z + LIFT, START.theta, grasp)
    swung = lift.copy()
    swung[0] += SWING
    width = BOX.grasp_width
    opening = min(cell.gripper.max_opening, width + 2 * cell.gripper.finger_clearance)
    parts, events, t = [], [], 0.0
    waypoints = [pre, None, grasp, None, lift, swung, lift, None]
    actions = [("open", opening), ("close", width), ("open", opening)]
    q = full(pre)
    for w in waypoints:
        if w is None:
            action, value = actions.pop(0)
            events.append({"t": t, "arm": ARM, "action": action, "object": 0, "opening": value})
            part = hold(q, DWELL, 0.01)
        else:
            new = full(w)
            part = time_polyline(
                np.asarray([q, new]),
                max_velocity=np.tile(lim.velocity, 2),
                max_acceleration=np.tile(lim.acceleration, 2),
                max_jerk=np.tile(lim.jerk, 2),
            )
            q = new
        parts.append(part)
        t += part.duration
    traj = concatenate(parts)
    return {
        "index": 0,
        "moves": [{"arm": ARM, "object": 0, "from": START.as_list(), "to": START.as_list()}],
        "trajectory": {"t": traj.t.tolist(), "q": traj.q.tolist(), "qd": traj.qd.tolist()},
        "gripper_events": events,
    }


def _slip(cell, step, timestep=None):
    """The box's drift in the hand over the swing [m]; optionally at another step.

    With ``timestep`` the pads get the friction time constant 2·timestep, as the model
    gives them at its own step.
    """
    sim = SimScene(cell, {0: BOX}, {0: START}, q=step["trajectory"]["q"][0])
    try:
        m = sim.model
        assert m.opt.timestep == pytest.approx(TIMESTEP)
        if timestep is not None:
            m.opt.timestep = timestep
            prefix = gripper_prefix(ARM)
            for side in ("left", "right"):
                for pad in ("pad1", "pad2"):
                    m.geom_solref[m.geom(f"{prefix}{side}_{pad}").id] = [2.0 * timestep, 1.0]
        slips: list[float] = []
        peak = {"w": 0.0}

        def watch(s):
            pan = s.arm_velocities()[6 * cell.arms.index(ARM)]
            peak["w"] = max(peak["w"], abs(float(pan)))

        play_step(sim, step, slips=slips, on_frame=watch, frame_period=0.01)
        assert peak["w"] > 0.8 * math.pi  # the pan really ran near its limit
        assert len(slips) == 1
        return slips[0]
    finally:
        sim.close()


@pytest.fixture(scope="module")
def step(cell):
    return _swing_step(cell)


def test_pads_keep_the_stiffest_friction_reference(cell):
    sim = SimScene(cell, {0: BOX}, {0: START})
    m = sim.model
    pads = [i for i in range(m.ngeom) if m.geom(i).name.endswith(("_pad1", "_pad2"))]
    assert len(pads) == 8
    for i in pads:
        assert m.geom_solref[i][0] == pytest.approx(2.0 * m.opt.timestep)
        assert m.geom_priority[i] > 0  # so the pad's solref is the contact's
    sim.close()


def test_a_box_swung_about_the_shoulder_stays_in_the_hand(cell, step):
    slip = _slip(cell, step)
    assert slip < 0.001, slip  # [m]; 0.51 mm measured (1.08 mm at a 0.002 s step)


def test_the_drift_is_a_discretisation_error_halving_with_the_step(cell, step):
    coarse = _slip(cell, step, timestep=2.0 * TIMESTEP)
    fine = _slip(cell, step)
    assert coarse > 0.0008, coarse  # visible at twice the step
    # Measured 1.08 / 0.51 / 0.24 mm at 0.002 / 0.001 / 0.0005 s; with Menagerie's 0.004 s
    # kept at 0.001 s it is 1.50 mm: the finer step helps only with the reference.
    assert 0.35 < fine / coarse < 0.65, (fine, coarse)
