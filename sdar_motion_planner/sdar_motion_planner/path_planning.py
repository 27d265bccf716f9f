"""12-DoF joint-space paths: direct interpolation first, OMPL RRTConnect otherwise.

State validity comes from a :class:`~.collision.CollisionScene` in whatever state
(objects on the table, held objects attached, finger openings) the caller set.
"""

from __future__ import annotations

import hashlib
import logging
import threading
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from .collision import CollisionScene

_log = logging.getLogger(__name__)

# Joint step [rad] at which timed trajectories are replayed between their samples, by the
# planner's final check and by `sdar validate` alike: the planner checks (with its margin)
# every state the checker will check.
TRAJECTORY_CHECK_RESOLUTION = 0.02
ou.setLogLevel(ou.LogLevel.LOG_WARN)
# OMPL's random numbers come from one process-wide seed generator: every RNG (the
# planner's state sampler, the path simplifier's) takes its seed from it when it is
# made. Each query re-seeds it, with the caller's seed (SDAR-M draws one per query from
# the step's seed) or else from the query itself (`_query_seed`), so that a query's path
# does not depend on what was planned before in the process (a long-running
# motion_planner_node answered the same request differently otherwise), and the lock
# keeps two threads' queries from drawing from one sequence.
_OMPL_LOCK = threading.Lock()


@dataclass(frozen=True, slots=True)
class PathOptions:
    """Path planning options.

    Attributes:
        resolution: largest joint step [rad] between checked states on a segment.
        search_resolution: coarser step [rad] OMPL uses while searching; its path is then
            re-checked at ``resolution`` (and searched again at that step if it fails).
        checks: state-validity checks per OMPL query at most: the search's budget. A
            count, not a time, so that a query's answer (and the plan) does not depend on
            the machine's speed or load; about 1 s of RRTConnect on the real cell here
            (~35 µs per check).
        timeout: wall-time cap per query [s], a guard only (reached before ``checks`` on
            a machine over ten times slower than this one).
        simplify: shortcut and reduce vertices of OMPL paths.
    """

    resolution: float = 0.02
    search_resolution: float = 0.03
    checks: int = 30_000
    timeout: float = 10.0
    simplify: bool = True

    def __post_init__(self) -> None:
        if self.checks < 1 or not self.timeout > 0:
            raise ValueError(
                f"PathOptions: checks must be >= 1 and timeout > 0 s, got checks="
                f"{self.checks}, timeout={self.timeout}"
            )


def densify(
    samples: npt.ArrayLike, resolution: float = TRAJECTORY_CHECK_RESOLUTION
) -> npt.NDArray[np.float64]:
    """Trajectory samples (N, n) plus straight-line states at most ``resolution`` apart."""
    q = np.asarray(samples, dtype=float)
    if len(q) < 2:
        return q
    d = np.diff(q, axis=0)
    steps = np.maximum(1, np.ceil(np.max(np.abs(d), axis=1) / resolution).astype(int))
    seg = np.repeat(np.arange(len(d)), steps)  # each new state's segment
    j = np.arange(len(seg)) - np.repeat(np.cumsum(steps) - steps, steps) + 1
    frac = j / steps[seg]  # 1/steps, 2/steps, ..., exactly 1 at each segment's end
    return np.concatenate([q[:1], q[seg] + frac[:, None] * d[seg]])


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
    seed: int | None = None,
) -> npt.NDArray[np.float64] | None:
    """Collision-free waypoints (K, 12) from start to goal, or None.

    Start and goal must themselves be valid. The direct segment is tried first. ``seed``
    (1 .. 2**31 - 1) seeds the search; default: a function of start, goal and resolution
    (any change of them in the last bit is another search).
    """
    options = options or PathOptions()
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    if scene.in_collision(start) or scene.in_collision(goal):
        return None
    if segment_free(scene, start, goal, options.resolution):
        return np.stack([start, goal])
    for step in dict.fromkeys(
        (max(options.search_resolution, options.resolution), options.resolution)
    ):
        path = _ompl_path(scene, start, goal, lower, upper, options, step, seed)
        if path is None:
            return None  # the search itself found none within its budget of checks
        if polyline_free(scene, path, options.resolution):
            return path
        _log.debug("OMPL path at %.3f rad failed the dense re-check", step)
    return None


def plan_arm_path(
    scene: CollisionScene,
    arm: int,
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    others: list[np.ndarray],
    *,
    lower: npt.ArrayLike,
    upper: npt.ArrayLike,
    resolution: float = TRAJECTORY_CHECK_RESOLUTION,
    candidates: int = 60,
) -> npt.NDArray[np.float64] | None:
    """One arm's waypoints (K, 6) from start to goal, clear of the other arm's ``others``.

    ``arm`` is 0 or 1; ``others`` are configurations (6,) of the other arm, where it will
    be while this arm moves (the asynchronous scheduler's detours): the path avoids all
    of them, in the scene (objects, held objects, fingers) as it stands. The direct
    segment first, else the shortest of ``candidates`` paths through one via point
    drawn around the segment (at 0.3, 0.6 and 1.0 rad spread) that is clear at
    ``resolution``; None when neither is. The draw has a fixed seed: a query's answer
    does not depend on what was planned before in the process.
    """
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    mine, theirs = slice(6 * arm, 6 * arm + 6), slice(6 * (1 - arm), 6 * (1 - arm) + 6)
    others = np.asarray(others, dtype=float).reshape(-1, 6)

    def clear(w: np.ndarray) -> bool:
        dense = densify(w, resolution)
        states = np.zeros((len(dense) * len(others), 12))
        states[:, mine] = np.repeat(dense, len(others), axis=0)
        states[:, theirs] = np.tile(others, (len(dense), 1))
        return not scene.in_collision_batch(states).any()

    if not clear(start[None]) or not clear(goal[None]):
        return None
    if clear(np.stack([start, goal])):
        return np.stack([start, goal])
    rng = np.random.default_rng(0)
    u = rng.uniform(0.2, 0.8, candidates)
    spread = np.repeat([0.3, 0.6, 1.0], -(-candidates // 3))[:candidates]
    vias = start + u[:, None] * (goal - start) + spread[:, None] * rng.normal(size=(candidates, 6))
    vias = np.clip(vias, lower, upper)
    length = np.linalg.norm(vias - start, axis=1) + np.linalg.norm(goal - vias, axis=1)
    for k in np.argsort(length, kind="stable"):
        w = np.stack([start, vias[k], goal])
        if clear(w):
            return w
    return None


def _query_seed(start: np.ndarray, goal: np.ndarray, step: float) -> int:
    """A seed (1 .. 2**31 - 1) that is a function of the query's start, goal and step."""
    key = np.concatenate([start, goal, [step]]).astype(np.float64).tobytes()
    return int.from_bytes(hashlib.blake2b(key, digest_size=4).digest()) % (2**31 - 1) + 1


def _reseed(seed: int) -> None:
    """Re-seed OMPL's seed generator (its 'already started' error silenced: intended)."""
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    try:
        ou.RNG.setSeed(seed)
    finally:
        ou.setLogLevel(level)


def _ompl_path(
    scene: CollisionScene,
    start: np.ndarray,
    goal: np.ndarray,
    lower,
    upper,
    options: PathOptions,
    step: float,
    seed: int | None,
) -> np.ndarray | None:
    with _OMPL_LOCK:
        _reseed(_query_seed(start, goal, step) if seed is None else seed)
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
        checked = [0]

        def valid(state) -> bool:
            checked[0] += 1
            for i in range(n):
                buf[i] = state[i]
            return not scene.in_collision(buf)

        setup.setStateValidityChecker(valid)
        si = setup.getSpaceInformation()
        si.setStateValidityCheckingResolution(step / space.getMaximumExtent())
        s, g = space.allocState(), space.allocState()
        for i in range(n):
            s[i], g[i] = float(start[i]), float(goal[i])
        setup.setStartAndGoalStates(s, g)
        setup.setPlanner(og.RRTConnect(si))
        budget = ob.plannerOrTerminationCondition(
            ob.PlannerTerminationCondition(lambda: checked[0] >= options.checks),
            ob.timedPlannerTerminationCondition(options.timeout),
        )
        if not setup.solve(budget) or not setup.haveExactSolutionPath():
            if checked[0] < options.checks:
                _log.warning(
                    "OMPL query stopped by its %.1f s guard after %d of %d checks: this "
                    "answer depends on the machine's speed",
                    options.timeout,
                    checked[0],
                    options.checks,
                )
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
        return out
