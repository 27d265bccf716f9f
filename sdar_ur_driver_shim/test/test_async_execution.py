"""The shim's rules for asynchronous motions: stages per arm, blocking events, coordination."""

import numpy as np
import pytest
from sdar_task_planner.coordination import blocking_indices
from sdar_ur_driver_shim.async_execution import arm_stages, may_start, start_delay
from sdar_ur_driver_shim.execution import DualTrajectory

NAMES = tuple(f"{a}_j{i}" for a in ("left", "right") for i in range(6))


def _block() -> tuple[DualTrajectory, list[float]]:
    """Left: moves 0-1 s, rests (grasp at 1.0 s) to 1.5 s, moves 1.5-2.5 s, rests to 4 s.

    Right: rests to 1 s, moves 1-3 s (through the left's grasp), rests to 4 s.
    """
    t = np.round(np.arange(0.0, 4.0 + 1e-9, 0.01), 6)
    q = np.zeros((len(t), 12))
    left = np.interp(t, [0.0, 1.0, 1.5, 2.5, 4.0], [0.0, 0.5, 0.5, 1.0, 1.0])
    right = np.interp(t, [0.0, 1.0, 3.0, 4.0], [0.0, 0.0, -0.8, -0.8])
    q[:, 0], q[:, 6] = left, right
    qd = np.zeros_like(q)  # constant speed inside each move, at rest at its ends
    qd[:, 0] = np.where(((t > 0.0) & (t < 1.0)) | ((t > 1.5) & (t < 2.5)), 0.5, 0.0)
    qd[:, 6] = np.where((t > 1.0) & (t < 3.0), -0.4, 0.0)
    return DualTrajectory(NAMES, t, q, qd), [1.0]


def test_an_arm_is_split_at_its_own_events_only():
    traj, _ = _block()
    # The left grasps at 1.0 s while the right moves: a stage boundary for the left only.
    times = [1.0]
    left = arm_stages(traj, NAMES[:6], [0], times, {0})
    right = arm_stages(traj, NAMES[6:], [], times, {0})
    assert [s.events for s in left] == [(), (0,)]
    assert left[1].blocking == (0,) and left[1].event_time == pytest.approx(1.0)
    # The dwell after the grasp is spent confirming: its motion starts at 1.5 s.
    assert left[1].start == pytest.approx(1.5, abs=0.011)
    assert len(right) == 1 and right[0].events == ()
    # The first motion's wait point is where the arm starts moving (the right at 1 s).
    assert right[0].start == pytest.approx(1.0, abs=0.011)


def test_a_grasp_while_its_own_arm_moves_is_refused():
    traj, _ = _block()
    with pytest.raises(ValueError, match=r"while left_j0 moves.*its own arm at rest"):
        arm_stages(traj, NAMES[:6], [0], [0.5], {0})


def test_grasps_and_releases_block_pre_shapes_do_not():
    arms = ["left", "left", "left", "right"]
    actions = ["open", "close", "open", "open"]  # pre-shape, grasp, release; right pre-shape
    assert blocking_indices(arms, actions, [0.0, 1.0, 3.0, 0.5]) == {1, 2}


def test_an_arm_waits_for_the_other_arms_blocking_events_and_clock():
    # The other arm's grasp at 2.0 s is not confirmed: a motion planned at 2.0 s or later
    # waits, one planned before may go.
    assert not may_start(2.0, other_progress=5.0, other_pending=[2.0], lead=0.1)
    assert may_start(1.9, other_progress=1.85, other_pending=[2.0], lead=0.1)
    # The other arm's clock is behind by more than the lead: wait.
    assert not may_start(3.0, other_progress=2.5, other_pending=[], lead=0.1)
    assert may_start(3.0, other_progress=2.95, other_pending=[], lead=0.1)
    assert may_start(3.0, other_progress=float("inf"), other_pending=[], lead=0.0)  # done


def test_a_motion_is_stamped_for_when_the_other_arms_clock_reaches_its_start():
    # The other arm 0.3 s of plan time short of the start, at half speed: 0.6 s from now.
    assert start_delay(3.0, 2.7, 0.5, least=0.05) == pytest.approx(0.6)
    # Standing or done: the least lead.
    assert start_delay(3.0, 2.7, 0.0, least=0.05) == 0.05
    assert start_delay(3.0, float("inf"), 1.0, least=0.05) == 0.05
    # Already past the start: never sooner than the least lead.
    assert start_delay(3.0, 3.2, 1.0, least=0.05) == 0.05
