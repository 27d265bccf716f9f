"""Each arm's part of a synchronous step (its *chunk*): as planned, or timed by its arm.

:func:`chunk_of` cuts an arm's columns out of the step as they were planned. A
synchronous step times both arms as one 12-DoF motion: each segment is
phase-synchronised over all twelve joints, so the arm with less to do moves as slowly as
the other. On its own timeline an arm need not: :func:`own_chunk_of` re-times its part
along its own waypoints with Ruckig at its own six joints' limits, flowing through them
as the step planner's motions do (:func:`.timing.via_velocities`), standing through each
of its gripper actions as long as in the step and not waiting where it waited for the
other arm. The waypoints are where the step's trajectory ends a segment: Ruckig ends
every segment at zero acceleration, exactly at its waypoint (the ends of a stretch at
constant velocity also count; they lie on the segment).

A re-timed chunk leaves the polyline between waypoints (the arm flows on its own curve)
and meets the other arm at other times than planned: :mod:`.async_schedule` keeps it
only where the whole block, checked at its actual times, stays collision-free.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from sdar_description.cell import Cell

from .markers import arm_tcp_path
from .timing import (
    JointLimits,
    TimedTrajectory,
    concatenate,
    distinct_waypoints,
    hold,
    time_segments,
    via_velocities,
)
from .validate import ARMS, REST_SPEED

# Sample period of the asynchronous timelines [s] (the planner's trajectories are
# sampled at 10 ms).
DT = 0.01
# An arm within this [rad] of a configuration in every joint is there: a chunk starts
# and ends where its step has the arm, well inside the checker's continuity tolerance.
POSITION_TOL = 1e-5
# Below this joint speed [rad/s] and acceleration [rad/s²] a sample of the step counts as
# at rest, and as a segment end (the planner's segments end exactly there).
_STILL = 1e-6
# A segment whose TCP moves less than this [m] sideways and more up or down is a
# vertical leg (an approach or a retreat).
_VERTICAL_XY = 1e-3
# How far [s] a gripper event may lie outside the rest it belongs to (rounding only).
_EVENT_TOL = 1e-6


def _pre_shape(event: Mapping[str, Any], first_close: float) -> bool:
    """An open before the arm's first grasp of the step: it only pre-shapes the fingers."""
    return event["action"] == "open" and float(event["t"]) < first_close


def _segment_ends(qdd: np.ndarray) -> np.ndarray:
    """Samples (of both arms' accelerations) that end a timed segment: at zero acceleration.

    A run of zero-acceleration samples is a cruise at constant velocity inside one
    segment: only its first and last sample are kept.
    """
    still = np.abs(qdd).max(axis=1) < _STILL
    inner = np.zeros_like(still)
    inner[1:-1] = still[:-2] & still[2:]
    return np.flatnonzero(still & ~inner)


def _direct(waypoints: np.ndarray, cell: Cell, arm: str) -> tuple[np.ndarray, np.ndarray]:
    """The waypoints without those inside a free leg: each leg straight in joint space.

    Kept: the ends and both ends of every vertical leg (the TCP straight down or up onto
    an object or its spot: the approach and retreat stay as planned); dropped: the
    path planner's vertices in between (they went around the other arm where it stood
    in the synchronous step). Also which of the kept segments are free legs (not
    vertical).
    """
    tcp = arm_tcp_path(cell, arm, waypoints)
    step = np.diff(tcp, axis=0)
    vertical = (np.hypot(step[:, 0], step[:, 1]) < _VERTICAL_XY) & (
        np.abs(step[:, 2]) > _VERTICAL_XY
    )
    keep = np.zeros(len(waypoints), dtype=bool)
    keep[[0, -1]] = True
    keep[:-1] |= vertical
    keep[1:] |= vertical
    kept = np.flatnonzero(keep)
    # A kept segment is vertical when it was one segment of a vertical leg.
    free = np.array([not (b == a + 1 and vertical[a]) for a, b in itertools.pairwise(kept)])
    return waypoints[keep], free


def own_timing(
    step: Mapping[str, Any],
    arm: str,
    cell: Cell,
    dt: float = DT,
    *,
    direct: bool = False,
    vias: Mapping[int, np.ndarray] | None = None,
    legs: list[tuple[np.ndarray, np.ndarray]] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]] | None:
    """``arm``'s motion in ``step`` timed alone: (q, qd, qdd) on a ``dt`` grid, events.

    The result runs from the arm's first motion (or its first gripper event, if that
    comes first and is not a pre-shape) to its last motion or the end of its last
    gripper hold; gripper events keep their order, each on a sample at which the arm
    stands, and their holds at least as long as in the step, at times relative to the
    start. None when the arm does not move in the step, the step has no accelerations
    (``qdd``), or one of its gripper events is not at one of the arm's rests.

    With ``direct``, each free leg (between two vertical legs, or a motion's ends) is one
    straight joint segment (:func:`_direct`); ``vias`` (free leg's index → (K, 6)
    waypoints) puts a planned path's inner waypoints on such a leg, and ``legs``, if
    given, collects each free leg's (start, end) in order, numbered as ``vias``.
    """
    traj = step["trajectory"]
    t = np.asarray(traj["t"], dtype=float)
    k = 6 * ARMS.index(arm)
    q = np.asarray(traj["q"], dtype=float)[:, k : k + 6]
    qd = np.asarray(traj["qd"], dtype=float)[:, k : k + 6]
    if "qdd" not in traj:
        return None  # without accelerations the segment ends cannot be found
    qdd_all = np.asarray(traj["qdd"], dtype=float)
    moving = np.abs(qd).max(axis=1) >= _STILL
    if not moving.any():
        return None
    limits = JointLimits.of_arms(cell.limits)
    ends = set(_segment_ends(qdd_all).tolist())
    events = sorted(
        (e for e in step.get("gripper_events", []) if e["arm"] == arm), key=lambda e: e["t"]
    )
    first_close = next((e["t"] for e in events if e["action"] == "close"), math.inf)
    # Alternating rests and motions. A rest keeps the arm's gripper events, and from the
    # first of them on its length in the step (the gripper's travel and settling, also
    # after the arm's last motion); a rest without an event of its own (waiting for the
    # other arm) is left out.
    parts, out_events, clock, i, n = [], [], 0.0, 0, len(t)
    leg_count = 0  # free legs so far (with ``direct``)
    while i < n:
        j = i
        while j < n and moving[j] == moving[i]:
            j += 1
        if moving[i]:
            a, b = max(i - 1, 0), min(j, n - 1)
            w = distinct_waypoints(q[sorted({a, b} | {m for m in ends if a < m < b})])
            if direct and len(w) >= 2:
                w, free = _direct(w, cell, arm)
                out = [w[:1]]
                for k in range(len(w) - 1):
                    if free[k]:
                        if legs is not None:
                            legs.append((w[k], w[k + 1]))
                        leg_count += 1
                        if vias and (leg_count - 1) in vias:
                            out.append(np.asarray(vias[leg_count - 1], dtype=float))
                    out.append(w[k + 1 : k + 2])
                w = distinct_waypoints(np.concatenate(out))
            if len(w) >= 2:
                v = via_velocities(w, limits)
                parts.append(concatenate(time_segments(w, limits, velocities=v, dt=dt)))
                clock += parts[-1].duration
        else:
            until = t[j - 1]
            here = [e for e in events if t[i] - _EVENT_TOL <= e["t"] <= until + _EVENT_TOL]
            events = [e for e in events if e not in here]
            if here and i == 0 and all(_pre_shape(e, first_close) for e in here):
                # Opening the fingers before the arm's first grasp, as the step starts: they
                # open as the arm sets off (as in chunk_of), the arm does not wait for them.
                out_events += [{**e, "t": 0.0} for e in here]
            elif here:
                # On the sample grid, so that the arm stands still at the event's sample.
                pad = math.ceil(clock / dt - 1e-9) * dt - clock
                if pad > 1e-12:
                    still = np.zeros((1, 6))
                    parts.append(TimedTrajectory(np.array([pad]), q[i][None], still, still))
                    clock += pad
                first = float(here[0]["t"])
                out_events += [{**e, "t": clock + float(e["t"]) - first} for e in here]
                if until - first > 0.0:
                    parts.append(hold(q[i], math.ceil((until - first) / dt - 1e-9) * dt, dt))
                    clock += parts[-1].duration
        i = j
    if events or not parts:
        return None  # an event off the arm's rests: not this planner's step
    whole = concatenate(parts)
    steps = max(1, math.ceil(whole.duration / dt - 1e-9))
    grid = np.minimum(dt * np.arange(steps + 1), whole.duration)

    def resample(values: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(grid, whole.t, values[:, c]) for c in range(6)], axis=1)

    rq, rqd, rqdd = resample(whole.q), resample(whole.qd), resample(whole.qdd)
    rqd[0] = rqd[-1] = 0.0
    rqdd[0] = rqdd[-1] = 0.0
    return rq, rqd, rqdd, out_events


@dataclass(slots=True)
class Chunk:
    """One arm's part of one synchronous step, on the :data:`DT` grid from 0.

    Attributes:
        arm, step: whose and which step's.
        q, qd, qdd: (n, 6) positions, velocities, accelerations.
        events: its gripper events, ``t`` relative to the chunk's start.
        moves: its moves in the step.
        offset: samples from the step's start to the chunk's start.
        timing: how it was made: ``planned`` (cut out of the step), ``own`` (re-timed by
            its arm, :func:`own_chunk_of`), ``direct`` (and its free legs straight) or
            ``detour`` (some of them re-planned around the other arm).
    """

    arm: str
    step: int
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    events: list[dict[str, Any]]
    moves: list[dict[str, Any]]
    offset: int
    timing: str = "planned"

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.q)


def chunk_of(step: Mapping[str, Any], arm: str) -> Chunk | None:
    """``arm``'s chunk of a synchronous step; None when the arm neither moves nor acts."""
    traj = step["trajectory"]
    t = np.asarray(traj["t"], dtype=float)
    k = 6 * ARMS.index(arm)
    cols = slice(k, k + 6)
    q = np.asarray(traj["q"], dtype=float)[:, cols]
    qd = np.asarray(traj["qd"], dtype=float)[:, cols]
    qdd = np.asarray(traj.get("qdd", np.zeros((len(t), 12))), dtype=float)[:, cols]
    own = sorted(
        (e for e in step.get("gripper_events", []) if e["arm"] == arm), key=lambda e: e["t"]
    )
    # Moving: faster than rest, or strictly between where the arm starts and ends (a small
    # move time-synchronised with the other arm's long one creeps below REST_SPEED for a
    # second or more: cut there, the chunk ended 1 mrad short of the step's end).
    active = np.abs(qd).max(axis=1) > REST_SPEED
    active |= (np.abs(q - q[0]).max(axis=1) > POSITION_TOL) & (
        np.abs(q - q[-1]).max(axis=1) > POSITION_TOL
    )
    moving = np.flatnonzero(active)
    if not len(moving) and not own:
        return None
    first = max(int(moving[0]) - 1, 0) if len(moving) else len(t) - 1
    last = min(int(moving[-1]) + 1, len(t) - 1) if len(moving) else 0
    # An open before the arm's first grasp only pre-shapes the fingers: it moves with the
    # chunk's start. Any other event keeps its place inside the chunk.
    first_close = next((e["t"] for e in own if e["action"] == "close"), math.inf)
    fixed = [e["t"] for e in own if not (e["action"] == "open" and e["t"] < first_close)]
    if fixed:
        first = min(first, int(np.searchsorted(t, min(fixed) - 1e-9)))
        if max(fixed) > t[last] - 1e-9:
            last = len(t) - 1
    last = max(last, first)
    t0 = t[first]
    n = math.ceil((t[last] - t0) / DT - 1e-9) + 1
    grid = np.minimum(t0 + DT * np.arange(n), t[last])

    def resample(values: np.ndarray, *, rest_end: bool) -> np.ndarray:
        out = np.stack([np.interp(grid, t, values[:, j]) for j in range(6)], axis=1)
        if rest_end:
            out[0] = 0.0 if first == 0 or np.abs(qd[first]).max() <= REST_SPEED else out[0]
            out[-1] = 0.0
        return out

    events = []
    for e in own:
        r = max(0.0, float(e["t"]) - t0)
        events.append({**e, "t": round(math.ceil(r / DT - 1e-6) * DT, 6)})
    moves = [dict(m) for m in step.get("moves", []) if m["arm"] == arm]
    return Chunk(
        arm,
        int(step["index"]),
        resample(q, rest_end=False),
        resample(qd, rest_end=True),
        resample(qdd, rest_end=True),
        events,
        moves,
        round(t0 / DT),
    )


def own_chunk_of(
    step: Mapping[str, Any],
    arm: str,
    cell: Cell,
    *,
    direct: bool = False,
    vias: Mapping[int, np.ndarray] | None = None,
    shorter: bool = True,
    legs: list[tuple[np.ndarray, np.ndarray]] | None = None,
) -> Chunk | None:
    """``arm``'s chunk of a synchronous step timed by its own limits (:func:`own_timing`).

    None when the arm does not move in the step, or when its own timing is not shorter
    than the chunk as planned (``planned``; with ``shorter`` False, any length will do).
    ``direct``, ``vias`` and ``legs`` as in :func:`own_timing`.
    """
    planned = chunk_of(step, arm)
    timed = (
        own_timing(step, arm, cell, direct=direct, vias=vias, legs=legs)
        if planned is not None
        else None
    )
    if timed is None or (shorter and len(timed[0]) >= planned.n):
        return None
    q, qd, qdd, events = timed
    lim = cell.limits
    if (q < np.asarray(lim.position_min)).any() or (q > np.asarray(lim.position_max)).any():
        return None  # the flowing curve leaves the joint range (the validator's limits)
    events = [{**e, "t": round(math.ceil(e["t"] / DT - 1e-6) * DT, 6)} for e in events]
    timing = "detour" if vias else "direct" if direct else "own"
    return Chunk(arm, planned.step, q, qd, qdd, events, planned.moves, planned.offset, timing)


def split_at_grasps(chunk: Chunk) -> list[Chunk]:
    """``chunk`` cut where its arm sets off after each grasp (one part without a grasp).

    Each cut lies on the last sample of the arm's rest after a ``close`` (the object held,
    the gripper's hold over), so every part starts and ends at rest and the arm may wait
    there, holding the object, for the other arm. The parts keep the chunk's moves; each
    event goes to the part it lies in, at its time from that part's start.
    """
    moving = np.abs(chunk.qd).max(axis=1) > REST_SPEED
    cuts = []
    for e in (e for e in chunk.events if e["action"] == "close"):
        k = round(e["t"] / DT)
        after = np.flatnonzero(moving[k:])
        if len(after) and 0 < k + int(after[0]) - 1 < chunk.n - 1:
            cuts.append(k + int(after[0]) - 1)
    bounds = [0, *sorted(set(cuts)), chunk.n - 1]
    parts, left = [], list(chunk.events)
    for a, b in itertools.pairwise(bounds):
        mine = [e for e in left if round(e["t"] / DT) <= b]  # an event on a cut: the earlier
        left = [e for e in left if e not in mine]
        events = [{**e, "t": round(e["t"] - a * DT, 6)} for e in mine]
        qd, qdd = chunk.qd[a : b + 1].copy(), chunk.qdd[a : b + 1].copy()
        qd[[0, -1]] = 0.0
        qdd[[0, -1]] = 0.0
        q = chunk.q[a : b + 1]
        parts.append(
            dataclasses.replace(chunk, q=q, qd=qd, qdd=qdd, events=events, offset=chunk.offset + a)
        )
    return parts
