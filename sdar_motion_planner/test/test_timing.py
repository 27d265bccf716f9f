"""Ruckig timing through waypoints: at rest on the straight line, or flowing through at speed."""

import numpy as np
import pytest
from sdar_motion_planner.timing import (
    JointLimits,
    concatenate,
    distinct_waypoints,
    time_polyline,
    time_segments,
    via_velocities,
)


@pytest.fixture(scope="module")
def limits(cell):
    lim = cell.limits
    return JointLimits(np.tile(lim.velocity, 2), np.tile(lim.acceleration, 2), np.tile(lim.jerk, 2))


@pytest.fixture(scope="module")
def waypoints(cell):
    """Home to retract on a straight line split in three, then on past home."""
    line = cell.home_q + np.array([0.0, 0.25, 0.6, 1.0])[:, None] * (cell.retract_q - cell.home_q)
    return distinct_waypoints(np.concatenate([line, [cell.home_q + 0.3]]))


def test_via_velocities_are_the_quickest_of_the_via_point_rules_multiples():
    lim = JointLimits(np.full(2, 3.0), np.full(2, 6.0), np.full(2, 60.0))
    # Joint 0 goes on through waypoint 1 and turns back at waypoint 2; joint 1 turns at 1.
    w = np.array([[0.0, 0.0], [1.0, 0.5], [2.0, 0.2], [1.5, 0.0]])
    v = via_velocities(w, lim)
    assert np.all(v[0] == 0.0) and np.all(v[-1] == 0.0)
    assert v[1, 0] > 0.0  # on through waypoint 1
    assert np.all(np.abs(v) <= 3.0)
    # The classic rule: a joint keeping its direction moves at the smaller of its mean
    # speeds over the two segments beside the waypoint (each rest to rest), a joint that
    # turns back stops; its multiples make the motion no slower than the rule itself.
    mean = np.array(
        [(w[k + 1] - w[k]) / time_segments(w[k : k + 2], lim)[0].duration for k in range(3)]
    )
    rule = np.zeros_like(w)
    rule[1:-1] = np.where(
        mean[:-1] * mean[1:] > 0,
        np.sign(mean[:-1]) * np.minimum(np.abs(mean[:-1]), np.abs(mean[1:])),
        0.0,
    )
    assert rule[1, 1] == 0.0 and rule[2, 0] == 0.0

    def duration(vel):
        return concatenate(time_segments(w, lim, velocities=vel)).duration

    assert duration(v) <= duration(rule) < duration(np.zeros_like(w))


def test_flowing_through_waypoints_keeps_the_limits_and_is_faster(waypoints, limits):
    v = via_velocities(waypoints, limits)
    assert np.abs(v[1:-1]).max() > 0.1  # it does pass waypoints at speed
    segments = time_segments(waypoints, limits, velocities=v, dt=0.01)
    for k, seg in enumerate(segments):
        np.testing.assert_allclose(seg.q[0], waypoints[k], atol=1e-12)
        np.testing.assert_allclose(seg.q[-1], waypoints[k + 1], atol=1e-9)
        np.testing.assert_allclose(seg.qd[0], v[k], atol=1e-9)
        np.testing.assert_allclose(seg.qd[-1], v[k + 1], atol=1e-6)
    flowing = concatenate(segments)
    at_rest = time_polyline(
        waypoints,
        max_velocity=limits.velocity,
        max_acceleration=limits.acceleration,
        max_jerk=limits.jerk,
    )
    assert np.all(np.diff(flowing.t) > 0)
    assert np.all(np.abs(flowing.qd) <= limits.velocity + 1e-9)
    assert np.all(np.abs(flowing.qdd) <= limits.acceleration + 1e-9)
    jerk = np.abs(np.diff(flowing.qdd, axis=0)) / np.diff(flowing.t)[:, None]
    assert np.all(jerk <= limits.jerk * 1.01 + 1e-6)
    np.testing.assert_allclose(flowing.qd[-1], 0.0, atol=1e-9)
    assert flowing.duration < 0.8 * at_rest.duration
    # Rest to rest, the motion stops at every waypoint.
    for w in waypoints[1:-1]:
        k = int(np.argmin(np.abs(at_rest.q - w).max(axis=1)))
        np.testing.assert_allclose(at_rest.qd[k], 0.0, atol=1e-9)


def test_repeated_waypoints_are_dropped_and_shapes_checked(waypoints, limits):
    doubled = np.concatenate([waypoints[:2], waypoints[1:]])
    np.testing.assert_array_equal(distinct_waypoints(doubled), waypoints)
    with pytest.raises(ValueError, match="velocities must have the waypoints' shape"):
        time_segments(waypoints, limits, velocities=np.zeros((2, 12)))
    still = time_polyline(
        np.stack([waypoints[0]] * 3),
        max_velocity=limits.velocity,
        max_acceleration=limits.acceleration,
        max_jerk=limits.jerk,
    )
    assert still.duration == 0.0 and len(still.t) == 1
