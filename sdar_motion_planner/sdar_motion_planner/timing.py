"""Time parameterisation with Ruckig: jerk-limited, through waypoints at speed or at rest.

A segment between two waypoints at rest is phase-synchronised, so all joints move
proportionally and the timed motion stays exactly on the straight joint-space segment
that was collision-checked. A waypoint may instead be passed at a velocity
(:func:`via_velocities`): the motion then flows through it on a smooth curve near the
polyline, which the caller must check itself (the samples, not the polyline). Community
Ruckig refuses intermediate waypoints, hence one call per segment, each from one
waypoint's position and velocity to the next one's, at zero acceleration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory


@dataclass(frozen=True)
class TimedTrajectory:
    """Samples of a 12-DoF trajectory.

    Attributes:
        t: (N,) time from the start [s], strictly increasing.
        q: (N, 12) positions [rad]; qd: velocities [rad/s]; qdd: accelerations [rad/s²].
    """

    t: npt.NDArray[np.float64]
    q: npt.NDArray[np.float64]
    qd: npt.NDArray[np.float64]
    qdd: npt.NDArray[np.float64]

    @property
    def duration(self) -> float:
        """Duration [s]."""
        return float(self.t[-1]) if len(self.t) else 0.0

    def shifted(self, offset: float) -> TimedTrajectory:
        """The same samples starting at ``offset`` [s]."""
        return TimedTrajectory(self.t + offset, self.q, self.qd, self.qdd)


@dataclass(frozen=True, slots=True)
class JointLimits:
    """Kinematic limits per joint for Ruckig, (n,) each.

    Attributes:
        velocity: [rad/s]; acceleration: [rad/s²]; jerk: [rad/s³].
    """

    velocity: npt.NDArray[np.float64]
    acceleration: npt.NDArray[np.float64]
    jerk: npt.NDArray[np.float64]

    @classmethod
    def of_arms(cls, limits, arms: int = 1) -> JointLimits:
        """The limits of ``arms`` arms side by side from a cell's per-arm ``limits``."""
        return cls(*(np.tile(np.asarray(v, dtype=float), arms) for v in (
            limits.velocity, limits.acceleration, limits.jerk
        )))  # fmt: skip


def hold(q: npt.ArrayLike, duration: float, dt: float) -> TimedTrajectory:
    """Stand still at q for ``duration`` [s] (gripper actions)."""
    q = np.asarray(q, dtype=float)
    steps = max(1, round(duration / dt))
    t = dt * np.arange(1, steps + 1)
    z = np.zeros((steps, len(q)))
    return TimedTrajectory(t, np.repeat(q[None], steps, axis=0), z, z.copy())


def standing(q: npt.ArrayLike) -> TimedTrajectory:
    """A single sample at t = 0: q at rest (a motion between equal waypoints)."""
    q = np.asarray(q, dtype=float)
    z = np.zeros((1, len(q)))
    return TimedTrajectory(np.zeros(1), q[None], z, z.copy())


def distinct_waypoints(waypoints: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """The waypoints (K, n) without repeats of the one before (zero-length segments)."""
    w = np.asarray(waypoints, dtype=float)
    if len(w) < 2:
        return w
    keep = np.concatenate([[True], np.max(np.abs(np.diff(w, axis=0)), axis=1) >= 1e-9])
    return w[keep]


class SegmentTimer:
    """Times single segments between waypoint states with one Ruckig instance.

    Each segment runs from a position and velocity to the next at zero acceleration.
    Phase synchronisation when both ends are at rest or move along the segment (a
    straight line); otherwise Ruckig falls back to time synchronisation (a curve).
    """

    def __init__(self, limits: JointLimits, dt: float = 0.01) -> None:
        n = len(limits.velocity)
        self.n, self.dt = n, dt
        self.velocity = np.asarray(limits.velocity, dtype=float)
        self._otg = Ruckig(n)
        self._inp = InputParameter(n)
        self._inp.max_velocity = list(map(float, limits.velocity))
        self._inp.max_acceleration = list(map(float, limits.acceleration))
        self._inp.max_jerk = list(map(float, limits.jerk))
        self._inp.synchronization = Synchronization.Phase

    def _trajectory(self, qa, va, qb, vb) -> Trajectory:
        inp = self._inp
        inp.current_position, inp.target_position = list(qa), list(qb)
        inp.current_velocity, inp.target_velocity = list(va), list(vb)
        inp.current_acceleration = inp.target_acceleration = [0.0] * self.n
        traj = Trajectory(self.n)
        result = self._otg.calculate(inp, traj)
        if result not in (Result.Working, Result.Finished):
            raise ValueError(f"Ruckig could not time a segment: {result}")
        return traj

    def duration(self, qa, va, qb, vb) -> float:
        """Shortest time [s] from (qa, va) to (qb, vb) within the limits."""
        return float(self._trajectory(qa, va, qb, vb).duration)

    def segment(self, qa, va, qb, vb) -> TimedTrajectory:
        """The segment sampled about every ``dt`` from t = 0 (qa, va) to its end (qb, vb)."""
        qa, va = np.asarray(qa, dtype=float), np.asarray(va, dtype=float)
        traj = self._trajectory(qa, va, qb, vb)
        steps = max(1, int(np.ceil(traj.duration / self.dt)))
        local = np.linspace(0.0, traj.duration, steps + 1)
        samples = [traj.at_time(float(x)) for x in local[1:]]
        q = np.array([qa] + [s[0] for s in samples])
        qd = np.array([va] + [s[1] for s in samples])
        qdd = np.concatenate([np.zeros((1, self.n)), np.array([s[2] for s in samples])])
        q[-1] = qb  # exactly on the waypoint (Ruckig ends within 1e-12)
        return TimedTrajectory(local, q, qd, qdd)


# Multiples of each direction's velocity tried at a waypoint by via_velocities.
VIA_FACTORS = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0)


def via_velocities(
    waypoints: npt.ArrayLike, limits: JointLimits, *, sweeps: int = 2
) -> npt.NDArray[np.float64]:
    """Velocities (K, n) [rad/s] at which to pass the waypoints; the ends at rest.

    Two directions are tried at each waypoint: the classic via-point rule's (a joint
    whose motion keeps its direction through the waypoint moves at the smaller of its
    mean speeds over the two segments beside it, each timed rest to rest; a joint that
    turns back stops there) and the central difference (the step from the waypoint
    before to the one after over the two segments' rest-to-rest time). Waypoint by
    waypoint, in ``sweeps`` passes, the one at the multiple (:data:`VIA_FACTORS`, within
    the velocity limits) that makes the two segments beside the waypoint quickest is
    kept; at rest is always a choice. Waypoints must be distinct
    (:func:`distinct_waypoints`).
    """
    w = np.asarray(waypoints, dtype=float)
    if len(w) < 3:
        return np.zeros_like(w)
    timer = SegmentTimer(limits)
    zero = np.zeros(w.shape[1])
    rest = np.array([timer.duration(w[k], zero, w[k + 1], zero) for k in range(len(w) - 1)])
    mean = (w[1:] - w[:-1]) / rest[:, None]
    before, after = mean[:-1], mean[1:]
    rule = np.zeros_like(w)
    rule[1:-1] = np.where(
        before * after > 0.0, np.sign(before) * np.minimum(np.abs(before), np.abs(after)), 0.0
    )
    central = np.zeros_like(w)
    central[1:-1] = (w[2:] - w[:-2]) / (rest[:-1] + rest[1:])[:, None]
    # The velocities a waypoint may take, by name: at rest, or a direction times a factor.
    choices: list[dict[tuple[str, float], np.ndarray]] = []
    for k in range(len(w)):
        here = {("rest", 0.0): zero}
        for name, direction in (("rule", rule[k]), ("central", central[k])):
            if np.any(direction):
                for f in VIA_FACTORS[1:]:
                    here[(name, f)] = np.clip(f * direction, -timer.velocity, timer.velocity)
        choices.append(here)
    chosen = [("rule", 1.0) if ("rule", 1.0) in c else ("rest", 0.0) for c in choices]
    chosen[0] = chosen[-1] = ("rest", 0.0)
    memo: dict[tuple[int, tuple[str, float], tuple[str, float]], float] = {}

    def segment(k: int, a: tuple[str, float], b: tuple[str, float]) -> float:
        key = (k, a, b)
        if key not in memo:
            memo[key] = timer.duration(w[k], choices[k][a], w[k + 1], choices[k + 1][b])
        return memo[key]

    for _ in range(sweeps):
        for k in range(1, len(w) - 1):
            best, best_c = np.inf, chosen[k]
            for c in choices[k]:
                d = segment(k - 1, chosen[k - 1], c) + segment(k, c, chosen[k + 1])
                if d < best - 1e-9:
                    best, best_c = d, c
            chosen[k] = best_c
    return np.array([choices[k][c] for k, c in enumerate(chosen)])


def time_segments(
    waypoints: npt.ArrayLike,
    limits: JointLimits,
    *,
    velocities: npt.ArrayLike | None = None,
    dt: float = 0.01,
) -> list[TimedTrajectory]:
    """Each segment of a polyline (K distinct waypoints, n joints) timed on its own.

    Segment k starts at t = 0 at waypoint k with ``velocities[k]`` (default: at rest)
    and ends at waypoint k + 1 with ``velocities[k + 1]``, sampled about every ``dt``
    [s]; :func:`concatenate` joins them.
    """
    w = np.asarray(waypoints, dtype=float)
    v = np.zeros_like(w) if velocities is None else np.asarray(velocities, dtype=float)
    if v.shape != w.shape:
        raise ValueError(f"velocities must have the waypoints' shape {w.shape}, got {v.shape}")
    timer = SegmentTimer(limits, dt)
    return [timer.segment(w[k], v[k], w[k + 1], v[k + 1]) for k in range(len(w) - 1)]


def time_polyline(
    waypoints: npt.ArrayLike,
    *,
    max_velocity: npt.ArrayLike,
    max_acceleration: npt.ArrayLike,
    max_jerk: npt.ArrayLike,
    dt: float = 0.01,
) -> TimedTrajectory:
    """Rest-to-rest jerk-limited timing through waypoints (K, n), sampled every ``dt``.

    The first sample is at t = 0 (the first waypoint); the last is the final waypoint
    at rest.
    """
    w = distinct_waypoints(waypoints)
    limits = JointLimits(
        np.asarray(max_velocity, dtype=float),
        np.asarray(max_acceleration, dtype=float),
        np.asarray(max_jerk, dtype=float),
    )
    if len(w) < 2:
        return standing(w[0])
    return concatenate(time_segments(w, limits, dt=dt))


def concatenate(parts: list[TimedTrajectory]) -> TimedTrajectory:
    """Join trajectories back to back (each part's t starts at 0 or dt)."""
    ts, qs, qds, qdds = [], [], [], []
    offset = 0.0
    for k, original in enumerate(parts):
        part = original
        if k > 0 and len(part.t) and part.t[0] == 0.0:  # drop the duplicated first sample
            part = TimedTrajectory(part.t[1:], part.q[1:], part.qd[1:], part.qdd[1:])
        ts.append(part.t + offset)
        qs.append(part.q)
        qds.append(part.qd)
        qdds.append(part.qdd)
        if len(part.t):
            offset = float(ts[-1][-1])
    return TimedTrajectory(
        np.concatenate(ts), np.concatenate(qs), np.concatenate(qds), np.concatenate(qdds)
    )
