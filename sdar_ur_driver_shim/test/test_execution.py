import numpy as np
import pytest
from sdar_ur_driver_shim.execution import (
    ScaledClock,
    check_trajectory,
    deceleration,
    finger_travel,
    split,
)

NAMES = [f"{a}_j{i}" for a in ("left", "right") for i in range(6)]


def test_split_keeps_each_arms_columns():
    q = np.arange(24.0).reshape(2, 12)
    traj = check_trajectory(NAMES, [0.0, 1.0], q, None, NAMES)
    (ln, lq, _), (rn, rq, _) = split(traj, [NAMES[:6], NAMES[6:]])
    assert ln == NAMES[:6] and rn == NAMES[6:]
    np.testing.assert_array_equal(lq, q[:, :6])
    np.testing.assert_array_equal(rq, q[:, 6:])


@pytest.mark.parametrize(
    ("names", "t", "q", "reason"),
    [
        (NAMES[::-1], [0, 1], np.zeros((2, 12)), "invalid joints"),
        (NAMES, [], np.zeros((0, 12)), "empty"),
        (NAMES, [0, 1], np.zeros((2, 11)), "positions must be"),
        (NAMES, [1, 1], np.zeros((2, 12)), "increase strictly"),
        (NAMES, [0, 1], np.full((2, 12), np.nan), "non-finite"),
    ],
)
def test_malformed_trajectories_are_named(names, t, q, reason):
    with pytest.raises(ValueError, match=reason):
        check_trajectory(names, t, q, None, NAMES)


def test_scaled_clock_follows_a_slowed_driver():
    clock = ScaledClock()
    assert clock.advance(0.5, start=1.0, scaling=1.0) == 0.0  # before the start stamp
    assert clock.advance(2.0, start=1.0, scaling=1.0) == pytest.approx(1.0)
    assert clock.advance(4.0, start=1.0, scaling=0.25) == pytest.approx(1.5)


def test_scaled_clock_counts_from_the_start_when_first_updated_late():
    clock = ScaledClock()
    assert clock.advance(1.25, start=1.0, scaling=1.0) == pytest.approx(0.25)
    assert clock.advance(1.20, start=1.0, scaling=1.0) == pytest.approx(0.25)  # stale update
    assert clock.advance(1.50, start=1.0, scaling=1.0) == pytest.approx(0.5)


def test_finger_travel_and_deceleration():
    assert finger_travel(0.085, 0.085, (0.0, 0.0425)) == 0.0
    assert finger_travel(0.0, 0.085, (0.0, 0.0425)) == pytest.approx(0.0425)
    assert finger_travel(0.045, 0.085, (0.0, 0.0425)) == pytest.approx(0.02)
    q, qd = deceleration([0.0, 1.0], [1.0, -2.0], duration=0.4)
    np.testing.assert_allclose(q[1], [0.2, 0.6])
    np.testing.assert_allclose(qd[1], [0.0, 0.0])
