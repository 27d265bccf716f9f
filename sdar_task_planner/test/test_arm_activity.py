"""Each arm's idle share of the makespan, on steps whose answer is known."""

import numpy as np
import pytest
from sdar_task_planner.arm_activity import arm_idle_fractions


def _step(t, left_moving, right_moving, events=()):
    """A step sampled at ``t``; each arm moves (1 rad/s on joint 0) where its mask says."""
    qd = np.zeros((len(t), 12))
    qd[:, 0] = np.asarray(left_moving, dtype=float)
    qd[:, 6] = np.asarray(right_moving, dtype=float)
    return {
        "trajectory": {"t": list(t), "qd": qd.tolist()},
        "gripper_events": [{"t": te, "arm": arm} for te, arm in events],
    }


def test_an_arm_waiting_for_the_other_is_idle():
    t = np.linspace(0.0, 4.0, 5)  # four 1 s intervals
    # Sequential: the left arm works for the first two seconds, the right for the last two.
    step = _step(t, [1, 1, 0, 0, 0], [0, 0, 0, 1, 1])
    idle = arm_idle_fractions([step])
    # left moves on [0, 2] (the interval into rest counts), right on [2, 4].
    assert idle == {"left": pytest.approx(0.5), "right": pytest.approx(0.5)}


def test_an_arm_whose_gripper_acts_is_not_idle_and_the_other_is():
    t = np.linspace(0.0, 4.0, 5)
    # Both move to t = 1, stand while the left gripper closes until t = 3, both move on.
    step = _step(t, [1, 0, 0, 0, 1], [1, 0, 0, 0, 1], events=[(1.0, "left")])
    idle = arm_idle_fractions([step])
    assert idle["left"] == pytest.approx(0.0)
    assert idle["right"] == pytest.approx(0.5)  # [1, 3] standing by
    # Two steps: the fractions are of the summed makespan.
    both = arm_idle_fractions([step, _step(t, [1] * 5, [0] * 5)])
    assert both == {"left": pytest.approx(0.0), "right": pytest.approx(6.0 / 8.0)}


def test_an_empty_plan_has_no_idle_time():
    assert arm_idle_fractions([]) == {"left": 0.0, "right": 0.0}
