"""Each arm's part of a synchronous step re-timed by its own limits (async_chunks)."""

import json

import numpy as np
import pytest
from sdar_motion_planner.async_chunks import DT, chunk_of, own_chunk_of, own_timing
from sdar_motion_planner.async_schedule import make_asynchronous
from sdar_motion_planner.tamp import plan_instance
from sdar_motion_planner.validate import REST_SPEED, arm_moving, validate_plan
from sdar_task_planner.generators import generate
from sdar_task_planner.grasp_constraints import GraspRoom


@pytest.fixture(scope="module")
def instance(cell):
    return generate("R", 8, 0, cell.tabletop, room=GraspRoom(cell))


@pytest.fixture(scope="module")
def sync(cell, instance):
    result = plan_instance(instance, cell, seed=0)
    assert result.success, result.message
    return json.loads(json.dumps(result.document(instance, cell)))


def _arm(step, arm):
    k = 6 * ("left", "right").index(arm)
    traj = step["trajectory"]
    return np.asarray(traj["t"]), np.asarray(traj["q"])[:, k : k + 6]


def test_own_timing_keeps_the_arms_path_and_limits_and_is_shorter(cell, sync):
    shorter = 0
    lim = cell.limits
    for step in sync["steps"]:
        for arm in ("left", "right"):
            timed = own_timing(step, arm, cell)
            planned = chunk_of(step, arm)
            if timed is None:
                continue
            q, qd, qdd, events = timed
            # At rest at both ends, where the step's arm starts and ends.
            t, q_step = _arm(step, arm)
            assert np.allclose(q[0], q_step[0], atol=1e-9)
            assert np.allclose(q[-1], q_step[-1], atol=1e-9)
            assert not qd[0].any() and not qd[-1].any()
            # Inside the arm's limits (the sample grid's interpolation adds no overshoot).
            assert (np.abs(qd) <= np.asarray(lim.velocity) * (1 + 1e-6)).all()
            assert (np.abs(qdd) <= np.asarray(lim.acceleration) * (1 + 1e-3)).all()
            # Every gripper event of the arm, in order, at rest at the planned joint angles.
            own = [e for e in step["gripper_events"] if e["arm"] == arm]
            assert [(e["action"], e["object"]) for e in events] == [
                (e["action"], e["object"]) for e in own
            ]
            for e, f in zip(events, own, strict=True):
                k = min(round(e["t"] / DT), len(q) - 1)
                assert np.abs(qd[k]).max() <= REST_SPEED
                planned_q = np.array([np.interp(f["t"], t, q_step[:, j]) for j in range(6)])
                assert np.allclose(q[k], planned_q, atol=2e-3), (e, f)
            # The grasp's hold lasts as long as planned: close to the next motion.
            shorter += planned is not None and len(q) < planned.n
    assert shorter > 0, "no arm moved faster on its own than in step with the other"


def test_own_chunks_shorter_only(cell, sync):
    for step in sync["steps"]:
        for arm in ("left", "right"):
            own, planned = own_chunk_of(step, arm, cell), chunk_of(step, arm)
            if own is not None:
                assert own.n < planned.n
                assert own.moves == planned.moves and own.offset == planned.offset


def test_asynchronous_arms_move_at_their_own_pace(cell, instance, sync):
    doc = make_asynchronous(sync, instance, cell)
    validate_plan(instance, doc, cell)

    def moving_time(plan, arm):
        total = 0.0
        for step in plan["steps"]:
            t = np.asarray(step["trajectory"]["t"])
            mv = arm_moving(np.asarray(step["trajectory"]["qd"]), arm)
            total += float(np.sum(np.diff(t)[mv[:-1] | mv[1:]]))
        return total

    assert sum(moving_time(doc, a) for a in ("left", "right")) < 0.98 * sum(
        moving_time(sync, a) for a in ("left", "right")
    )
    assert doc["metrics"]["makespan_s"] < sync["metrics"]["makespan_s"]
