"""Time parameterisation with Ruckig: jerk-limited, rest to rest through waypoints.

Each segment is phase-synchronised, so all joints move proportionally and the
timed motion stays exactly on the straight joint-space segment that was
collision-checked. Community Ruckig refuses intermediate waypoints, hence one
call per segment.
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


def hold(q: npt.ArrayLike, duration: float, dt: float) -> TimedTrajectory:
    """Stand still at q for ``duration`` [s] (gripper actions)."""
    q = np.asarray(q, dtype=float)
    steps = max(1, round(duration / dt))
    t = dt * np.arange(1, steps + 1)
    z = np.zeros((steps, len(q)))
    return TimedTrajectory(t, np.repeat(q[None], steps, axis=0), z, z.copy())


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
    w = np.asarray(waypoints, dtype=float)
    n = w.shape[1]
    otg = Ruckig(n)
    inp = InputParameter(n)
    inp.max_velocity = list(map(float, max_velocity))
    inp.max_acceleration = list(map(float, max_acceleration))
    inp.max_jerk = list(map(float, max_jerk))
    inp.synchronization = Synchronization.Phase
    ts, qs, qds, qdds = [np.zeros(1)], [w[:1]], [np.zeros((1, n))], [np.zeros((1, n))]
    t0 = 0.0
    for k in range(len(w) - 1):
        if np.max(np.abs(w[k + 1] - w[k])) < 1e-9:
            continue
        inp.current_position = list(w[k])
        inp.target_position = list(w[k + 1])
        inp.current_velocity = inp.current_acceleration = [0.0] * n
        inp.target_velocity = inp.target_acceleration = [0.0] * n
        traj = Trajectory(n)
        result = otg.calculate(inp, traj)
        if result not in (Result.Working, Result.Finished):
            raise ValueError(f"Ruckig could not time segment {k}: {result}")
        steps = max(1, int(np.ceil(traj.duration / dt)))
        local = np.linspace(traj.duration / steps, traj.duration, steps)
        samples = [traj.at_time(float(x)) for x in local]
        ts.append(t0 + local)
        qs.append(np.array([s[0] for s in samples]))
        qds.append(np.array([s[1] for s in samples]))
        qdds.append(np.array([s[2] for s in samples]))
        t0 += traj.duration
    return TimedTrajectory(
        np.concatenate(ts), np.concatenate(qs), np.concatenate(qds), np.concatenate(qdds)
    )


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
