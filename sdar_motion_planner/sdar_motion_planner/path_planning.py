"""12-DoF joint-space paths: direct interpolation first, OMPL RRTConnect otherwise.

State validity comes from a :class:`~.collision.CollisionScene` in whatever state
(objects on the table, held objects attached, finger openings) the caller set.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from .collision import CollisionScene

_log = logging.getLogger(__name__)
ou.setLogLevel(ou.LogLevel.LOG_WARN)
# OMPL's sampler seed is process-wide: fixing it makes one `sdar plan` run reproducible.
ou.RNG.setSeed(1)


@dataclass(frozen=True, slots=True)
class PathOptions:
    """Path planning options.

    Attributes:
        resolution: largest joint step [rad] between checked states on a segment.
        timeout: OMPL time budget per query [s].
        simplify: shortcut and reduce vertices of OMPL paths.
    """

    resolution: float = 0.02
    timeout: float = 1.0
    simplify: bool = True


def segment_free(
    scene: CollisionScene, qa: npt.ArrayLike, qb: npt.ArrayLike, resolution: float
) -> bool:
    """True when the straight joint-space segment qa → qb is collision-free."""
    qa, qb = np.asarray(qa, dtype=float), np.asarray(qb, dtype=float)
    steps = max(1, int(np.ceil(np.max(np.abs(qb - qa)) / resolution)))
    states = qa + np.linspace(0.0, 1.0, steps + 1)[:, None] * (qb - qa)
    return not scene.in_collision_batch(states).any()


def polyline_free(scene: CollisionScene, waypoints: npt.ArrayLike, resolution: float) -> bool:
    """True when every segment of a joint-space polyline is collision-free."""
    w = np.asarray(waypoints, dtype=float)
    return all(segment_free(scene, w[k], w[k + 1], resolution) for k in range(len(w) - 1))


def plan_path(
    scene: CollisionScene,
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    *,
    lower: npt.ArrayLike,
    upper: npt.ArrayLike,
    options: PathOptions | None = None,
) -> npt.NDArray[np.float64] | None:
    """Collision-free waypoints (K, 12) from start to goal, or None.

    Start and goal must themselves be valid. The direct segment is tried first.
    """
    options = options or PathOptions()
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    if scene.in_collision(start) or scene.in_collision(goal):
        return None
    if segment_free(scene, start, goal, options.resolution):
        return np.stack([start, goal])
    n = len(start)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    lower, upper = np.asarray(lower), np.asarray(upper)
    for i in range(n):
        bounds.setLow(i, float(min(lower[i], start[i], goal[i])))
        bounds.setHigh(i, float(max(upper[i], start[i], goal[i])))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    buf = np.empty(n)

    def valid(state) -> bool:
        for i in range(n):
            buf[i] = state[i]
        return not scene.in_collision(buf)

    setup.setStateValidityChecker(valid)
    si = setup.getSpaceInformation()
    si.setStateValidityCheckingResolution(options.resolution / space.getMaximumExtent())
    s, g = space.allocState(), space.allocState()
    for i in range(n):
        s[i], g[i] = float(start[i]), float(goal[i])
    setup.setStartAndGoalStates(s, g)
    setup.setPlanner(og.RRTConnect(si))
    if not setup.solve(options.timeout) or not setup.haveExactSolutionPath():
        return None
    path = setup.getSolutionPath()
    if options.simplify:
        simplifier = og.PathSimplifier(si)
        simplifier.reduceVertices(path)
        simplifier.ropeShortcutPath(path)
        simplifier.reduceVertices(path)
    states = path.getStates()
    out = np.array([[st[i] for i in range(n)] for st in states])
    out[0], out[-1] = start, goal
    if not polyline_free(scene, out, options.resolution):  # defensive: re-check densely
        _log.debug("OMPL path failed the dense re-check")
        return None
    return out
