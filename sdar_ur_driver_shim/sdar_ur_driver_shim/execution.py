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


def check_trajectory(
    names: Sequence[str],
    t: Sequence[float],
    q: Sequence[Sequence[float]],
    qd: Sequence[Sequence[float]] | None,
    expected: Sequence[str],
) -> DualTrajectory:
    """Validate a 12-DoF trajectory against the expected joint names.

    Raises:
        ValueError: with a message naming the problem (``invalid joints: …`` for names).
    """
    if list(names) != list(expected):
        raise ValueError(f"invalid joints: expected {list(expected)}, got {list(names)}")
    if len(t) == 0:
        raise ValueError("empty trajectory")
    tt = np.asarray(t, dtype=float)
    qq = np.asarray(q, dtype=float)
    if qq.shape != (len(tt), len(expected)):
        raise ValueError(f"positions must be ({len(tt)}, {len(expected)}), got {qq.shape}")
    if not (np.all(np.isfinite(qq)) and np.all(np.isfinite(tt))):
        raise ValueError("trajectory has non-finite values")
    if np.any(np.diff(tt) <= 0) or tt[0] < 0:
        raise ValueError("time_from_start must increase strictly")
    vv = None
    if qd is not None and len(qd):
        vv = np.asarray(qd, dtype=float)
        if vv.shape != qq.shape:
            raise ValueError(f"velocities must be {qq.shape}, got {vv.shape}")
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


def finger_travel(opening: float, max_opening: float, joint_range: tuple[float, float]) -> float:
    """Finger joint position [m] (per pad, 0 = open) for an opening [m]."""
    return min(max(0.5 * (max_opening - opening), joint_range[0]), joint_range[1])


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
