"""Execution logic of the shim without ROS: splitting, scaled time, tolerances, grippers.

The shim sends each arm its half of the 12-DoF trajectory with one common start
stamp, then follows the drivers: trajectory time advances at each driver's
speed scaling (the scaled JTC does the same), so a slowed arm is followed, not
flagged. Both arms share one clock: the shim advances by the smaller scaling,
which keeps the two halves synchronised as planned.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class DualTrajectory:
    """A 12-DoF trajectory: knot times (N,) [s], positions and velocities (N, 12)."""

    names: tuple[str, ...]
    t: npt.NDArray[np.float64]
    q: npt.NDArray[np.float64]
    qd: npt.NDArray[np.float64] | None

    @property
    def duration(self) -> float:
        """Nominal duration [s]."""
        return float(self.t[-1])

    def at(self, elapsed: float) -> npt.NDArray[np.float64]:
        """Positions (12,) at trajectory time ``elapsed`` (linear between knots)."""
        return np.array([np.interp(elapsed, self.t, self.q[:, j]) for j in range(self.q.shape[1])])


class InvalidJointsError(ValueError):
    """The trajectory's joint names are not the drivers' (INVALID_JOINTS)."""


@dataclass(frozen=True)
class JointLimits:
    """Limits a trajectory must keep, per joint in the 12-DoF order (from the cell file).

    Attributes:
        position_min, position_max: (12,) [rad], the controllers' range.
        velocity: (12,) [rad/s]; acceleration: (12,) [rad/s²].
        tolerance: fraction above the velocity and acceleration limits still accepted
            (rounding in the planner's timing), e.g. 0.05.
    """

    position_min: npt.NDArray[np.float64]
    position_max: npt.NDArray[np.float64]
    velocity: npt.NDArray[np.float64]
    acceleration: npt.NDArray[np.float64]
    tolerance: float = 0.05


def _field(values: Sequence[Sequence[float]] | None, k: int) -> Sequence[float]:
    return () if values is None or k >= len(values) else values[k]


def _check_point_fields(
    k: int, names: Sequence[str], fields: dict[str, Sequence[float]], first: dict[str, int]
) -> None:
    n = len(names)
    for field, values in fields.items():
        size = len(values)
        if field == "positions" and size != n:
            raise ValueError(f"point {k} has {size} positions, expected {n}")
        if size not in (0, n):
            raise ValueError(f"point {k} has {size} {field}, expected 0 or {n}")
        if field != "positions" and (size == n) != (first[field] == n):
            have, lack = (k, 0) if size == n else (0, k)
            raise ValueError(
                f"point {k}: {field} on some points only (point {have} has them, point "
                f"{lack} not): give them on every point or on none"
            )
        for j, v in enumerate(values):
            if not np.isfinite(v):
                raise ValueError(f"point {k}: {names[j]} {field[:-1]} is non-finite ({v})")


def _check_limits(
    names: Sequence[str],
    tt: npt.NDArray[np.float64],
    qq: npt.NDArray[np.float64],
    vv: npt.NDArray[np.float64] | None,
    aa: npt.NDArray[np.float64] | None,
    limits: JointLimits,
) -> None:
    over = 1.0 + limits.tolerance
    low = np.argwhere(qq < limits.position_min - 1e-9)
    high = np.argwhere(qq > limits.position_max + 1e-9)
    for k, j in (*low[:1], *high[:1]):
        raise ValueError(
            f"point {k}: {names[j]} position {qq[k, j]:.4f} rad is outside its limits "
            f"[{limits.position_min[j]:.4f}, {limits.position_max[j]:.4f}] rad"
        )
    for field, values, limit, unit in (
        ("velocity", vv, limits.velocity, "rad/s"),
        ("acceleration", aa, limits.acceleration, "rad/s²"),
    ):
        if values is None:
            continue
        bad = np.argwhere(np.abs(values) > limit * over)
        if bad.size:
            k, j = bad[0]
            raise ValueError(
                f"point {k}: {names[j]} {field} {values[k, j]:.3f} {unit} is beyond the "
                f"cell's limit of {limit[j]:.3f} {unit}"
            )
    if len(tt) > 1:
        implied = np.abs(np.diff(qq, axis=0)) / np.diff(tt)[:, None]
        bad = np.argwhere(implied > limits.velocity * over)
        if bad.size:
            k, j = bad[0]
            raise ValueError(
                f"points {k}-{k + 1}: {names[j]} moves {abs(qq[k + 1, j] - qq[k, j]):.3f} rad "
                f"in {tt[k + 1] - tt[k]:.3f} s ({implied[k, j]:.3f} rad/s), beyond the "
                f"cell's velocity limit of {limits.velocity[j]:.3f} rad/s"
            )


def check_trajectory(
    names: Sequence[str],
    t: Sequence[float],
    q: Sequence[Sequence[float]],
    qd: Sequence[Sequence[float]] | None,
    expected: Sequence[str],
    *,
    qdd: Sequence[Sequence[float]] | None = None,
    limits: JointLimits | None = None,
) -> DualTrajectory:
    """Validate a 12-DoF trajectory against the expected joint names and the limits.

    ``q``, ``qd`` and ``qdd`` are per point (a point may carry no velocities or
    accelerations, but then none may); velocities and accelerations are checked
    against ``limits`` where given, and so is the velocity implied by consecutive
    positions.

    Raises:
        InvalidJointsError: the names are not ``expected`` (in that order).
        ValueError: anything else, naming the point, the joint and the value.
    """
    if list(names) != list(expected):
        raise InvalidJointsError(f"invalid joints: expected {list(expected)}, got {list(names)}")
    if len(t) == 0:
        raise ValueError("empty trajectory")
    if len(q) != len(t):
        raise ValueError(f"{len(t)} times but {len(q)} points of positions")
    first = {"velocities": len(_field(qd, 0)), "accelerations": len(_field(qdd, 0))}
    for k in range(len(t)):
        if not np.isfinite(t[k]):
            raise ValueError(f"point {k}: time_from_start is non-finite ({t[k]})")
        fields = {
            "positions": q[k],
            "velocities": _field(qd, k),
            "accelerations": _field(qdd, k),
        }
        _check_point_fields(k, expected, fields, first)
    tt = np.asarray(t, dtype=float)
    qq = np.asarray(q, dtype=float)
    if tt[0] < 0:
        raise ValueError(f"point 0: time_from_start {tt[0]} s is negative")
    back = np.flatnonzero(np.diff(tt) <= 0)
    if back.size:
        k = int(back[0]) + 1
        raise ValueError(
            f"point {k}: time_from_start must increase strictly ({tt[k]:.4f} s after "
            f"{tt[k - 1]:.4f} s)"
        )
    vv = np.asarray(qd, dtype=float) if first["velocities"] else None
    aa = np.asarray(qdd, dtype=float) if first["accelerations"] else None
    if limits is not None:
        _check_limits(expected, tt, qq, vv, aa, limits)
    return DualTrajectory(tuple(names), tt, qq, vv)


def split(
    traj: DualTrajectory, arm_joints: Sequence[Sequence[str]]
) -> list[tuple[list[str], npt.NDArray[np.float64], npt.NDArray[np.float64] | None]]:
    """Per arm: (joint names, positions (N, 6), velocities (N, 6) or None)."""
    out = []
    for joints in arm_joints:
        idx = [traj.names.index(j) for j in joints]
        out.append((list(joints), traj.q[:, idx], None if traj.qd is None else traj.qd[:, idx]))
    return out


class ScaledClock:
    """Trajectory time advanced by the drivers' speed scaling."""

    def __init__(self) -> None:
        self.elapsed = 0.0
        self._last: float | None = None

    def advance(self, now: float, start: float, scaling: float) -> float:
        """Advance to controller time ``now`` [s]; returns the trajectory time [s]."""
        if now < start:
            self._last = now
            return 0.0
        # Count from the start stamp even when the first update comes after it (late
        # messages); a stale (older) update adds nothing.
        last = start if self._last is None else max(self._last, start)
        self.elapsed += max(0.0, scaling) * max(0.0, now - last)
        self._last = max(now, self._last if self._last is not None else now)
        return self.elapsed


class ClockRate:
    """Driver-clock seconds per wall second, from recent (wall, stamp) pairs.

    1 for a real robot; a simulation's real-time factor otherwise (1 when unknown or
    paused, so lead times never shrink to nothing).
    """

    def __init__(self, window: float = 1.0) -> None:
        self.window = window
        self._samples: list[tuple[float, float]] = []

    def add(self, wall: float, stamp: float) -> None:
        """Record a measurement stamped ``stamp`` [s] received at ``wall`` [s]."""
        if self._samples and stamp < self._samples[-1][1]:
            self._samples.clear()  # the driver's clock restarted
        self._samples.append((wall, stamp))
        while len(self._samples) > 2 and wall - self._samples[0][0] > self.window:
            self._samples.pop(0)

    def rate(self) -> float:
        """The current rate, clamped to [1, 100]."""
        if len(self._samples) < 2:
            return 1.0
        (w0, s0), (w1, s1) = self._samples[0], self._samples[-1]
        if w1 - w0 < 0.1:
            return 1.0
        return min(max((s1 - s0) / (w1 - w0), 1.0), 100.0)


def finger_travel(opening: float, max_opening: float, joint_range: tuple[float, float]) -> float:
    """Finger joint position [m] (per pad, 0 = open) for an opening [m]."""
    return min(max(0.5 * (max_opening - opening), joint_range[0]), joint_range[1])


class FingerWatch:
    """Decides when a commanded finger has settled, from its measured positions.

    Settled = at the commanded travel, or moved away from where it was commanded and
    then still for ``window`` [s] (closed on an object). A finger that has not started
    moving yet (the command is still on its way) is never settled.
    """

    def __init__(
        self, commanded: float, start: float, *, window: float, motion: float, at: float = 1e-3
    ) -> None:
        self.commanded, self.start = commanded, start
        self.window, self.motion, self.at = window, motion, at
        self.history: list[tuple[float, float]] = []

    def update(self, t: float, x: float) -> bool:
        """Add a measurement at time ``t`` [s]; True once settled."""
        self.history.append((t, x))
        if abs(x - self.commanded) <= self.at:
            return True
        if abs(x - self.start) <= max(self.at, 2.0 * self.motion):
            return False
        # The window's samples and the last one before it (the position at its start).
        first = next(k for k, (s, _) in enumerate(self.history) if s >= t - self.window)
        recent = [v for _, v in self.history[max(first - 1, 0) :]]
        return t - self.history[0][0] >= self.window and max(recent) - min(recent) < self.motion


def deceleration(
    q: npt.ArrayLike, qd: npt.ArrayLike, *, duration: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """A stop: positions (2, n) and velocities (2, n) from the current state to rest.

    Constant deceleration over ``duration`` [s]: the arm travels v·T/2 more and stops.
    """
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    stop = q + 0.5 * qd * duration
    return np.stack([q, stop]), np.stack([qd, np.zeros_like(qd)])


@dataclass(frozen=True)
class Segment:
    """Part of a motion between gripper actions.

    Attributes:
        events: indices of the gripper events actuated and confirmed before ``motion``.
        t_offset: plan time [s] of the motion's first knot.
        motion: the arm motion after those events (time from 0), or None when the arms
            only wait (the gripper dwell the plan holds is spent confirming instead).
    """

    events: tuple[int, ...]
    t_offset: float
    motion: DualTrajectory | None


def _velocity_at(traj: DualTrajectory, t: float) -> npt.NDArray[np.float64]:
    if traj.qd is not None:
        return np.array([np.interp(t, traj.t, traj.qd[:, j]) for j in range(traj.qd.shape[1])])
    if len(traj.t) < 2:
        return np.zeros(traj.q.shape[1])
    k = int(np.clip(np.searchsorted(traj.t, t), 1, len(traj.t) - 1))
    return (traj.q[k] - traj.q[k - 1]) / (traj.t[k] - traj.t[k - 1])


def slice_trajectory(traj: DualTrajectory, a: float, b: float) -> DualTrajectory:
    """The part of ``traj`` between plan times ``a`` < ``b`` [s], re-timed from 0."""
    inside = (traj.t > a + 1e-9) & (traj.t < b - 1e-9)
    t = np.concatenate([[a], traj.t[inside], [b]])
    q = np.stack([traj.at(a), *traj.q[inside], traj.at(b)])
    qd = None
    if traj.qd is not None:
        qd = np.stack([_velocity_at(traj, a), *traj.qd[inside], _velocity_at(traj, b)])
    return DualTrajectory(traj.names, t - a, q, qd)


def trim_hold(traj: DualTrajectory, tol: float = 1e-6) -> DualTrajectory | None:
    """Drop the leading knots that hold still; None when the whole motion holds still."""
    moved = np.flatnonzero(np.abs(traj.q - traj.q[0]).max(axis=1) > tol)
    if moved.size == 0:
        return None
    first = max(int(moved[0]) - 1, 0)
    qd = None if traj.qd is None else traj.qd[first:]
    return DualTrajectory(traj.names, traj.t[first:] - traj.t[first], traj.q[first:], qd)


def segments(
    traj: DualTrajectory,
    event_times: Sequence[float],
    *,
    rest_speed: float = 0.01,
    rule: str = "grippers are actuated only with both arms at rest",
) -> list[Segment]:
    """Split a motion at its gripper events, which must fall where both arms are at rest.

    A gripper is actuated only with the arms still, then confirmed from its finger
    joint before the arms move on: firing by the clock alone lets a late driver close
    the fingers before the hand has arrived (or after it has left).

    Raises:
        ValueError: an event lies outside the motion or while an arm moves.
    """
    times = np.asarray(event_times, dtype=float)
    for k, t in enumerate(times):
        if not np.isfinite(t) or t < -1e-9 or t > traj.duration + 1e-6:
            raise ValueError(
                f"gripper event {k} at t={t:.3f} s lies outside the motion "
                f"(0 to {traj.duration:.3f} s)"
            )
        speed = np.abs(_velocity_at(traj, float(t)))
        if speed.max() > rest_speed:
            j = int(speed.argmax())
            raise ValueError(
                f"gripper event {k} at t={t:.3f} s while {traj.names[j]} moves at "
                f"{speed[j]:.3f} rad/s: {rule}"
            )
    boundaries = sorted({round(float(t), 6) for t in times} | {0.0})
    boundaries = [b for b in boundaries if b < traj.duration - 1e-6]
    out = []
    for k, a in enumerate(boundaries):
        b = boundaries[k + 1] if k + 1 < len(boundaries) else traj.duration
        events = tuple(int(i) for i in np.flatnonzero(np.abs(times - a) < 1e-6))
        motion = slice_trajectory(traj, a, b)
        if motion.qd is not None:
            # Checked at rest above; exact zeros, as a JTC demands of a final point.
            if events:
                motion.qd[0] = 0.0
            if k + 1 < len(boundaries):
                motion.qd[-1] = 0.0
        offset = a
        if events:
            trimmed = trim_hold(motion)  # the dwell is spent confirming the gripper
            offset += motion.duration - (trimmed.duration if trimmed is not None else 0.0)
            motion = trimmed
        out.append(Segment(events, offset, motion))
    late = tuple(int(i) for i in np.flatnonzero(times >= traj.duration - 1e-6))
    if late:
        out.append(Segment(late, traj.duration, None))
    return out
