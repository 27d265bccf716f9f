"""Each arm's part of a synchronous step re-timed by its own limits (async_chunks)."""

import json
import subprocess
import sys

import numpy as np
import pytest
from sdar_motion_planner.async_chunks import (
    DT,
    POSITION_TOL,
    chunk_of,
    own_chunk_of,
    own_timing,
    split_at_grasps,
)
from sdar_motion_planner.async_schedule import make_asynchronous
from sdar_motion_planner.evaluation import Case, case_instance
from sdar_motion_planner.tamp import plan_instance
from sdar_motion_planner.validate import REST_SPEED, arm_moving, validate_plan
from sdar_task_planner.generators import generate
from sdar_task_planner.grasp_constraints import GraspRoom
from sdar_task_planner.instance_io import save_instance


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


def _hold_after(t, qd, time):
    """Time [s] from ``time`` until the arm moves again (to the end if it does not)."""
    k = int(np.searchsorted(t, time - 1e-9))
    moving = np.flatnonzero(np.abs(qd[k:]).max(axis=1) > REST_SPEED)
    return float(t[k + moving[0]] - t[k]) if len(moving) else float(t[-1] - t[k])


def test_own_timing_keeps_the_arms_path_events_holds_and_limits(cell, sync):
    shorter = 0
    lim = cell.limits
    for step in sync["steps"]:
        for arm in ("left", "right"):
            timed = own_timing(step, arm, cell)
            planned = chunk_of(step, arm)
            if timed is None:
                continue
            q, qd, qdd, events = timed
            grid = DT * np.arange(len(q))
            # At rest at both ends, where the step's arm starts and ends.
            t, q_step = _arm(step, arm)
            k = 6 * ("left", "right").index(arm)
            qd_step = np.asarray(step["trajectory"]["qd"])[:, k : k + 6]
            assert np.allclose(q[0], q_step[0], atol=1e-9)
            assert np.allclose(q[-1], q_step[-1], atol=1e-9)
            # Inside the arm's limits (the sample grid's interpolation adds no overshoot).
            assert (np.abs(qd) <= np.asarray(lim.velocity) * (1 + 1e-6)).all()
            assert (np.abs(qdd) <= np.asarray(lim.acceleration) * (1 + 1e-3)).all()
            assert (q >= np.asarray(lim.position_min)).all()
            assert (q <= np.asarray(lim.position_max)).all()
            # Every gripper event of the arm, in order, on a sample where the arm stands at
            # the planned joint angles, and held at least as long as planned.
            own = [e for e in step["gripper_events"] if e["arm"] == arm]
            assert [(e["action"], e["object"]) for e in events] == [
                (e["action"], e["object"]) for e in own
            ]
            first_close = min((e["t"] for e in own if e["action"] == "close"), default=1e9)
            for e, f in zip(events, own, strict=True):
                k = round(e["t"] / DT)
                assert abs(e["t"] / DT - k) < 1e-6 and k <= len(q) - 1
                assert np.abs(qd[k]).max() < 1e-12
                planned_q = np.array([np.interp(f["t"], t, q_step[:, j]) for j in range(6)])
                assert np.allclose(q[k], planned_q, atol=1e-6), (e, f)
                if not (f["action"] == "open" and f["t"] < first_close and f["t"] <= t[0]):
                    held = _hold_after(grid, qd, e["t"])
                    assert held >= _hold_after(t, qd_step, f["t"]) - 1e-6, (e, f)
            shorter += planned is not None and len(q) < planned.n
    assert shorter > 0, "no arm moved faster on its own than in step with the other"


def test_own_timing_refuses_a_step_without_accelerations_or_with_a_stray_event(cell, sync):
    step = next(s for s in sync["steps"] if own_chunk_of(s, "left", cell) is not None)
    assert own_timing(step, "left", cell) is not None
    bare = {**step, "trajectory": {k: v for k, v in step["trajectory"].items() if k != "qdd"}}
    assert own_timing(bare, "left", cell) is None and own_chunk_of(bare, "left", cell) is None
    # A grasp moved into the middle of the arm's motion belongs to no rest.
    t, _ = _arm(step, "left")
    events = [dict(e) for e in step["gripper_events"]]
    close = next(e for e in events if e["arm"] == "left" and e["action"] == "close")
    moving = np.flatnonzero(
        np.abs(np.asarray(step["trajectory"]["qd"])[:, :6]).max(axis=1) > 10 * REST_SPEED
    )
    close["t"] = float(t[moving[len(moving) // 2]])
    assert own_timing({**step, "gripper_events": events}, "left", cell) is None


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


def test_a_chunk_cut_at_its_grasps_waits_only_holding_the_object(cell, sync):
    cut = 0
    for step in sync["steps"]:
        for arm in ("left", "right"):
            for chunk in filter(None, (chunk_of(step, arm), own_chunk_of(step, arm, cell))):
                parts = split_at_grasps(chunk)
                closes = [e for e in chunk.events if e["action"] == "close"]
                assert len(parts) <= len(closes) + 1
                cut += len(parts) > 1
                # The parts put end to end are the chunk: same samples, same events at
                # the same times, each part at rest where it starts and ends.
                q = np.concatenate([parts[0].q, *(p.q[1:] for p in parts[1:])])
                assert np.array_equal(q, chunk.q)
                starts = np.cumsum([0] + [p.n - 1 for p in parts[:-1]])
                events = [
                    {**e, "t": round(e["t"] + DT * s, 6)}
                    for s, p in zip(starts, parts, strict=True)
                    for e in p.events
                ]
                assert [(e["action"], e["object"]) for e in events] == [
                    (e["action"], e["object"]) for e in chunk.events
                ]
                assert np.allclose([e["t"] for e in events], [e["t"] for e in chunk.events])
                for s, p in zip(starts, parts, strict=True):
                    assert p.offset == chunk.offset + s and p.moves == chunk.moves
                    assert not p.qd[[0, -1]].any() and not p.qdd[[0, -1]].any()
                    assert np.abs(chunk.qd[s]).max() <= REST_SPEED
                # Every part but the last ends holding: its last event is a grasp.
                for p in parts[:-1]:
                    assert p.events and p.events[-1]["action"] == "close"
    assert cut > 0, "no chunk was cut at a grasp"


def test_a_free_leg_goes_around_the_other_arms_timed_trajectory(cell, cell_file, tmp_path):
    """M12-s1 of paper, planned as a user does (``sdar plan --async`` on its instance
    file): where an arm's straight leg meets the other arm at their actual times, the
    scheduler plans the leg again around the other arm (a detour chunk), and the plan
    holds at its times, with drift and late grippers."""
    instance = case_instance(Case("M", 12, 1), cell)
    path, out = tmp_path / "m12.yaml", tmp_path / "plan.json"
    save_instance(instance, path)
    run = [sys.executable, "-c", "import sys; from sdar_motion_planner.cli import main; "
           "sys.exit(main(sys.argv[1:]))", "--cell", str(cell_file), "plan", "--async",
           str(path), "--out", str(out)]  # fmt: skip
    subprocess.run(run, check=True, capture_output=True, timeout=600)
    doc = json.loads(out.read_text())
    validate_plan(instance, doc, cell)
    kinds = doc["timelines"]["chunks"]
    assert kinds.get("detour", 0) >= 1, kinds
    assert doc["metrics"]["makespan_s"] < doc["metrics"]["synchronous_makespan_s"]


def test_an_arm_creeping_below_rest_speed_is_cut_where_the_step_leaves_it():
    """A small move time-synchronised with the other arm's long one creeps below the rest
    speed for seconds: the arm's chunk still ends where the step leaves the arm (it ended
    1 mrad short, and the next block did not start where this one ended)."""
    t = np.round(np.arange(0.0, 2.001, 0.01), 6)
    q = np.zeros((len(t), 12))
    u = t / t[-1]
    q[:, 0] = 0.001 * u  # left: 1 mrad in 2 s (0.0005 rad/s)
    q[:, 6] = 1.0 * (3 * u**2 - 2 * u**3)  # right: 1 rad, rest to rest
    qd = np.gradient(q, t, axis=0)
    qd[[0, -1]] = 0.0
    step = {"index": 0, "trajectory": {"t": t.tolist(), "q": q.tolist(), "qd": qd.tolist()},
            "gripper_events": [], "moves": []}  # fmt: skip
    for arm, cols in (("left", slice(0, 6)), ("right", slice(6, 12))):
        chunk = chunk_of(step, arm)
        assert chunk is not None, arm
        assert np.abs(chunk.q[-1] - q[-1, cols]).max() <= POSITION_TOL
        assert np.abs(chunk.q[0] - q[0, cols]).max() <= POSITION_TOL
