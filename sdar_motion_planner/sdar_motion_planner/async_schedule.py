"""Asynchronous plans (``sdar-timelines/1``): each arm on its own timeline.

A synchronous SDAR plan starts both arms' parts of a step together and ends the step
when the slower arm is done. Here each arm's part of each step (its *chunk*: the
step's columns of that arm from its first motion to its last, with its gripper events)
is moved as early as its own previous chunk, the objects and the other arm allow:

- an arm's chunks keep their order; an arm stands still between them;
- a grasp or release waits until the other arm has let go of that object, or of an
  object whose footprint it touches (and moved on);
- the two arms' timelines, objects following the grippers, keep SDAR-M's clearance at
  their actual times (:func:`.validate.check_timeline`), with either arm up to
  :data:`DRIFT_TOLERANCE` behind the other, and when a gripper is later than that
  (:func:`.validate.check_delays`: the coordination the driver shim keeps).

Each chunk is first tried timed by its own arm's limits (:func:`.async_chunks.own_chunk_of`:
not slowed to the other arm's pace), each free leg straight (``direct``: the path
planner's detours went around the other arm where it stood in the synchronous step) or
along the planned path: both arms so, then one; of those feasible at their earliest, the
one that ends first; else one arm delayed by :data:`SCAN_STEP` at a time behind the
other, or one arm's chunk cut at its grasp and the arm waiting there, holding the object
(:meth:`AsyncScheduler._place_split`), whichever ends first; else after the block's end.
Else (and, when the re-timed chunks could not go at their earliest, where the planned
chunks end sooner) the chunks as planned go at their earliest if feasible,
else as early before the synchronous start as stays feasible (searched from it
backwards). Where a re-timed chunk meets the other arm on one of its free legs, that
leg may also be planned again around the other arm's timed trajectory
(:meth:`AsyncScheduler._detour`). When nothing holds, or the placement would end later
than the step run synchronously after the block, the step runs as
planned, synchronously, after both arms have finished: the current *block* ends there
(both arms at rest, nothing held) and a new one begins (its chunks re-timed, or with a
detour, where that holds). A block that would take longer than its steps one after
the other is replaced by those steps, each a block of its own. A block of several
steps, or of one step whose chunks were re-timed, is a plan step of mode
``asynchronous``: one 12-DoF trajectory on the block's clock with each arm's gripper
events (the acting arm at rest), its moves in the order they are carried out; a block
of one step as planned is that step unchanged.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sdar_description.cell import Cell
from sdar_task_planner.arm_activity import arm_idle_fractions
from sdar_task_planner.arrangement import Instance, Pose2
from sdar_task_planner.geometry import footprint_distance
from sdar_task_planner.plan_format import ASYNC_MODE, TIMELINES_FORMAT

from .async_chunks import DT, Chunk, chunk_of, own_chunk_of, split_at_grasps
from .collision import CollisionScene
from .motion_types import MotionOptions
from .path_planning import plan_arm_path
from .validate import (
    ARMS,
    REST_SPEED,
    PlanViolation,
    TableState,
    ValidationOptions,
    check_delays,
    check_timeline,
    set_scene,
    shifted,
)

# Footprints closer than this [m] make two gripper events depend on each other: the
# later one in the synchronous plan stays after the other arm has let go.
RELATED_GAP = 0.03
# Step [s] of the search for a step's start between the synchronous and the earliest.
SCAN_STEP = 0.25
# Longest wait [s] tried for a part of a chunk cut at a grasp (the arm holding the object).
MAX_PART_DELAY = 3.0
# A detour (:meth:`AsyncScheduler._detour`): how many of the other arm's configurations
# one free leg is re-planned around at most, and how far [rad] from a free leg a
# collision may lie to count as on it.
DETOUR_ROUNDS = 3
DETOUR_REACH = 0.3
# How far [s] either arm may run behind the other on its timeline (its gripper confirmed
# late, a slower speed scaling): every block is checked with each arm this late (plan
# header ``drift_tolerance_s``; the driver shim's async_timing_tolerance must not exceed
# it).
DRIFT_TOLERANCE = 0.1


@dataclass(slots=True)
class _Block:
    """The block being built: each arm's chunks at their start samples."""

    q0: np.ndarray
    state: TableState
    chunks: list[tuple[int, Chunk]] = field(default_factory=list)
    steps: list[dict[str, Any]] = field(default_factory=list)
    # The table state just before a trial's first sample, by (chunks in the block, that
    # sample, which arm runs late or None): only the block's own events lie before it.
    prefixes: dict[tuple[int, int, str | None], TableState] = field(default_factory=dict)

    def free(self, arm: str) -> int:
        """Sample at which ``arm`` has finished its last chunk."""
        ends = [s + c.n - 1 for s, c in self.chunks if c.arm == arm]
        return max(ends, default=0)

    def end(self) -> int:
        return max((s + c.n - 1 for s, c in self.chunks), default=0)

    def arrays(
        self, extra: list[tuple[int, Chunk]] = ()
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """t, q, qd, qdd (both arms, each holding between its chunks) and the events."""
        chunks = sorted([*self.chunks, *extra], key=lambda sc: sc[0])
        n = max((s + c.n for s, c in chunks), default=1)
        t = DT * np.arange(n)
        q = np.repeat(self.q0[None, :], n, axis=0)
        qd = np.zeros((n, 12))
        qdd = np.zeros((n, 12))
        events = []
        for arm in ARMS:
            k = 6 * ARMS.index(arm)
            cols = slice(k, k + 6)
            for s, c in (sc for sc in chunks if sc[1].arm == arm):
                q[s : s + c.n, cols] = c.q
                q[s + c.n :, cols] = c.q[-1]
                qd[s : s + c.n, cols] = c.qd
                qdd[s : s + c.n, cols] = c.qdd
                events += [{**e, "t": round(DT * s + e["t"], 6)} for e in c.events]
        events.sort(key=lambda e: (e["t"], ARMS.index(e["arm"])))
        return t, q, qd, qdd, events


def _polyline_distance(x: np.ndarray, w: np.ndarray) -> float:
    """Euclidean distance [rad] from joint positions ``x`` to the polyline ``w`` (K, n)."""
    a, d = w[:-1], np.diff(w, axis=0)
    length = np.maximum((d * d).sum(axis=1), 1e-18)
    u = np.clip(((x - a) * d).sum(axis=1) / length, 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + u[:, None] * d - x, axis=1)))


def _samples(step: Mapping[str, Any]) -> int:
    """Samples of a synchronous step's trajectory on the :data:`DT` grid."""
    return round(float(step["trajectory"]["t"][-1]) / DT) + 1


def _end(placed: list[tuple[int, Chunk]]) -> int:
    """The sample at which the last of the placed chunks ends."""
    return max(s + c.n for s, c in placed)


class AsyncScheduler:
    """Turns a synchronous plan into blocks of asynchronous timelines.

    Args:
        instance: the instance the plan solves.
        cell: the cell.
        options: the checker's tolerances (the validator's defaults).
        margin: clearance [m] every state the scheduler places keeps, as every state
            SDAR-M plans does (default: SDAR-M's ``collision_margin``). The checker's 0
            is not enough for motions that run: at 0, a carried object grazed another
            between two checked states in the mesh replay of R30-s0 (scale), pushed it
            55 mm, and the later grasp of that object closed on nothing.
    """

    def __init__(
        self,
        instance: Instance,
        cell: Cell,
        options: ValidationOptions | None = None,
        *,
        margin: float | None = None,
    ) -> None:
        self.instance, self.cell = instance, cell
        # Only the verdicts of the trials count here: collisions are not named.
        self.options = dataclasses.replace(options or ValidationOptions(), explain=False)
        self.margin = MotionOptions().collision_margin if margin is None else float(margin)
        self.scene = CollisionScene(cell, instance.objects, margin=self.margin)
        self.checks = 0

    def _event_pose(self, event: Mapping[str, Any], moves: list[dict[str, Any]]) -> Pose2:
        move = next(m for m in moves if int(m["object"]) == int(event["object"]))
        return Pose2(*move["from" if event["action"] == "close" else "to"])

    def _earliest(self, block: _Block, chunk: Chunk) -> int:
        """First start sample of ``chunk`` after its arm and every related event allow."""
        start = block.free(chunk.arm)
        others = [(s, o) for s, o in block.chunks if o.arm != chunk.arm]
        objects = self.instance.objects
        for e in chunk.events:
            if e["action"] == "open" and not any(
                int(m["object"]) == int(e["object"]) for m in chunk.moves
            ):
                continue  # a pre-shape
            pose = self._event_pose(e, chunk.moves)
            oid = int(e["object"])
            for s, other in others:
                for f in other.events:
                    if not any(int(m["object"]) == int(f["object"]) for m in other.moves):
                        continue
                    foid = int(f["object"])
                    related = foid == oid or (
                        footprint_distance(
                            objects[oid], pose, objects[foid], self._event_pose(f, other.moves)
                        )
                        < RELATED_GAP
                    )
                    if related:
                        k = round(f["t"] / DT)
                        moving = np.flatnonzero(np.abs(other.qd[k:]).max(axis=1) > REST_SPEED)
                        let_go = s + k + (int(moving[0]) if len(moving) else other.n - 1 - k)
                        start = max(start, let_go - round(e["t"] / DT))
        return start

    def _check_from(self, block: _Block, t, q, events, w0: int, late: str | None = None) -> None:
        """Check the timeline from sample ``w0`` on (the events before it only followed).

        ``late``: the arm whose timeline runs :data:`DRIFT_TOLERANCE` late in ``t, q``.
        """
        split = t[w0] - 1e-9
        key = (len(block.chunks), w0, late)
        state = block.prefixes.get(key)
        if state is None:
            state = check_timeline(
                self.scene, self.instance, self.cell, t, q,
                [e for e in events if e["t"] < split], block.state, where="schedule",
                options=self.options, collisions=False,
            )  # fmt: skip
            block.prefixes[key] = state
        check_timeline(
            self.scene, self.instance, self.cell, t[w0:], q[w0:],
            [e for e in events if e["t"] >= split], state, where="schedule", options=self.options,
        )  # fmt: skip

    def _feasible(self, block: _Block, trial: list[tuple[int, Chunk]]) -> bool:
        """The block with ``trial`` added stays collision-free and robust to late grippers."""
        return self._violation(block, trial) is None

    def _violation(self, block: _Block, trial: list[tuple[int, Chunk]]) -> PlanViolation | None:
        """What goes wrong with ``trial`` added to the block (see :meth:`_feasible`), or None."""
        self.checks += 1
        t, q, qd, _, events = block.arrays(trial)
        w0 = min(s for s, _ in trial)
        try:
            self._check_from(block, t, q, events, w0)
            check_delays(
                self.scene, self.instance, self.cell, t, q, qd, events, block.state,
                where="schedule", options=self.options, after=float(t[w0]),
            )  # fmt: skip
            for arm in ARMS:
                self._check_from(block, *shifted(t, q, events, arm, DRIFT_TOLERANCE), w0, arm)
        except PlanViolation as err:
            return err
        return None

    def schedule(self, plan: Mapping[str, Any]) -> dict[str, Any]:
        """The asynchronous plan document of a synchronous, successful ``plan``.

        Raises:
            ValueError: the plan failed, has no trajectories, or is already asynchronous.
        """
        steps = list(plan.get("steps", []))
        if not plan.get("success") or not steps or any(not s.get("trajectory") for s in steps):
            raise ValueError("only a successful plan with trajectories can be made asynchronous")
        if any(s.get("mode") == ASYNC_MODE for s in steps):
            raise ValueError("the plan is asynchronous already")
        wall = time.perf_counter()
        q0 = np.asarray(steps[0]["trajectory"]["q"][0], dtype=float)
        openings = dict.fromkeys(ARMS, self.cell.gripper.max_opening)
        block = _Block(q0, TableState(dict(self.instance.start), {}, openings))
        blocks: list[_Block] = []
        for step in steps:
            chunks = [c for arm in ARMS if (c := chunk_of(step, arm)) is not None]
            mixes = self._own_mixes(step, chunks)
            placed = None
            if block.chunks and chunks:
                placed, earliest = self._place_own(block, step, mixes)
                if not earliest:  # the chunks as planned may still end sooner
                    planned = self._place(block, chunks)
                    if placed is None or (planned is not None and _end(planned) < _end(placed)):
                        placed = planned
                if placed is not None and _end(placed) > block.end() + _samples(step):
                    placed = None  # later than the step run synchronously after the block
            if placed is None:  # the step after both arms have finished
                if block.steps:
                    blocks.append(block)
                    block = self._next_block(block)
                own = next(
                    (p for m in mixes if self._feasible(block, p := [(c.offset, c) for c in m])),
                    None,
                )
                if own is None and mixes:
                    detour = self._detour(block, step, mixes[0])
                    own = None if detour is None else detour[1]
                placed = own or [(c.offset, c) for c in chunks]
                if own is None and placed and not self._feasible(block, placed):
                    # Not robust to a late gripper on its own timelines (e.g. one arm
                    # acting while the other moves): the step stays synchronous, alone.
                    block.chunks += placed
                    block.steps.append(step)
                    blocks.append(block)
                    block = self._next_block(block)
                    continue
            block.chunks += placed
            block.steps.append(step)
        if block.steps:
            blocks.append(block)
        blocks, out_steps = self._no_longer_than_planned(blocks)
        doc = dict(plan)
        doc["steps"] = out_steps
        doc["timelines"] = {
            "format": TIMELINES_FORMAT,
            "sample_period_s": DT,
            "drift_tolerance_s": DRIFT_TOLERANCE,
            "synchronous_steps": len(steps),
            "blocks": len(out_steps),
            "schedule_time_s": round(time.perf_counter() - wall, 4),
            "checks": self.checks,
            # How the chunks on the timelines were made (async_chunks.Chunk.timing).
            "chunks": dict(sorted(Counter(c.timing for b in blocks for _, c in b.chunks).items())),
        }
        metrics = dict(plan.get("metrics", {}))
        metrics["synchronous_makespan_s"] = metrics.get("makespan_s")
        metrics["makespan_s"] = round(sum(s["trajectory"]["t"][-1] for s in out_steps), 4)
        metrics["arm_idle_fraction"] = arm_idle_fractions(out_steps)
        doc["metrics"] = metrics
        return doc

    def _no_longer_than_planned(
        self, blocks: list[_Block]
    ) -> tuple[list[_Block], list[dict[str, Any]]]:
        """The blocks and their plan steps, each block no longer than its steps planned.

        A block that would take longer than its synchronous steps one after the other (a
        detour's chunk may be longer than planned, and a new block's first step need not
        end as synchronously) is replaced by those steps, each a block of its own: every
        block starts and ends with both arms at rest where the synchronous plan has them,
        so the other blocks stand as they are.
        """
        kept: list[_Block] = []
        out: list[dict[str, Any]] = []
        for block in blocks:
            planned = sum(float(s["trajectory"]["t"][-1]) for s in block.steps)
            step = self._block_step(block, len(out))
            if float(step["trajectory"]["t"][-1]) <= planned + 1e-6:
                kept.append(block)
                out.append(step)
                continue
            for s in block.steps:
                chunks = [(c.offset, c) for a in ARMS if (c := chunk_of(s, a))]
                single = _Block(block.q0, block.state, chunks, [s])
                kept.append(single)
                out.append(self._block_step(single, len(out)))
        return kept, out

    def _next_block(self, block: _Block) -> _Block:
        """An empty block starting where ``block`` ends (both arms and every object)."""
        t, q, _, _, events = block.arrays()
        state = check_timeline(
            self.scene, self.instance, self.cell, t, q, events, block.state,
            where="schedule", options=self.options, collisions=False,
        )  # fmt: skip
        return _Block(q[-1].copy(), state)

    def _own_mixes(self, step: Mapping[str, Any], chunks: list[Chunk]) -> list[list[Chunk]]:
        """The step's chunks with each arm timed alone (:func:`.async_chunks.own_chunk_of`).

        Both arms re-timed with straight free legs, then along their paths; then one arm
        straight and the other along its path, then one re-timed and the other as
        planned; none where neither is shorter.
        """
        mixes = []
        own = {c.arm: o for c in chunks if (o := own_chunk_of(step, c.arm, self.cell))}
        direct = {
            c.arm: o
            for c in chunks
            if (o := own_chunk_of(step, c.arm, self.cell, direct=True))
            and not (c.arm in own and np.array_equal(o.q, own[c.arm].q))  # nothing straightened
        }
        for fast in (direct, own):
            if fast:
                mixes.append([fast.get(c.arm, own.get(c.arm, c)) for c in chunks])
        if len(direct) == 2:
            mixes += [
                [direct[c.arm] if c.arm == arm else own.get(c.arm, c) for c in chunks]
                for arm in ARMS
            ]
        if len(own) == 2:
            mixes += [[own[c.arm] if c.arm == arm else c for c in chunks] for arm in ARMS]
        unique = {tuple(map(id, mix)): mix for mix in mixes}  # the first of equal mixes
        return list(unique.values())

    def _place_own(
        self, block: _Block, step: Mapping[str, Any], mixes: list[list[Chunk]]
    ) -> tuple[list[tuple[int, Chunk]] | None, bool]:
        """Starts for a mix of re-timed chunks in ``block`` (or None), and whether at earliest.

        Each mix with every chunk at its earliest, the feasible one that ends first kept
        (then by the sum of both ends); else the first
        mix (both arms re-timed, where both are shorter) with one arm at its earliest and
        the other delayed by
        :data:`SCAN_STEP` at a time (at most until the first has finished), the one that
        ends first kept, or one arm's free legs re-planned around the other arm
        (:meth:`_detour`) or its chunk in parts (:meth:`_place_split`) where that ends
        sooner; else the mix that ends first where the planned chunks would start
        synchronously (after the block's end).
        """
        found = None
        for mix in mixes:
            trial = [(self._earliest(block, c), c) for c in mix]
            key = (_end(trial), sum(s + c.n for s, c in trial))
            if (found is None or key < found[0]) and self._feasible(block, trial):
                found = (key, trial)
        if found is not None:
            return found[1], True
        if not mixes:
            return None, False
        others = [self._detour(block, step, mixes[0]), self._place_split(block, mixes[0])]
        best, scan = None, round(SCAN_STEP / DT)
        for lead in (0, 1) if len(mixes[0]) == 2 else ():
            first, second = mixes[0][lead], mixes[0][1 - lead]
            s0 = self._earliest(block, first)
            s1 = self._earliest(block, second)
            for s in range(max(s1, s0) + scan, s0 + first.n + scan, scan):
                trial = [(s0, first), (s, second)]
                end = max(s0 + first.n, s + second.n)
                if best is not None and end >= best[0]:
                    break
                if self._feasible(block, trial):
                    best = (end, trial)
                    break
        for other in others:
            if other is not None and (best is None or other[0] < best[0]):
                best = other
        if best is None:  # after the block's end, the mix that ends first
            trials = [[(block.end() + c.offset, c) for c in mix] for mix in mixes]
            for trial in sorted(trials, key=_end):
                if self._feasible(block, trial):
                    return trial, False
        return (None if best is None else best[1]), False

    def _state_at(self, block: _Block, trial: list[tuple[int, Chunk]], when: float) -> TableState:
        """The table (objects, held objects, fingers) at time ``when`` of the block + trial."""
        t, q, _, _, events = block.arrays(trial)
        return check_timeline(
            self.scene, self.instance, self.cell, t, q, [e for e in events if e["t"] < when],
            block.state, where="schedule", options=self.options, collisions=False,
        )  # fmt: skip

    def _detour(
        self, block: _Block, step: Mapping[str, Any], mix: list[Chunk]
    ) -> tuple[int, list[tuple[int, Chunk]]] | None:
        """``mix`` at its earliest with one arm's free legs re-planned around the other arm.

        Space-time planning by constraints: the arm's chunk (its free legs straight) is
        checked at its actual times against the other arm's timed trajectory; where they
        meet on one of its free legs, that leg is planned again (:func:`.path_planning.
        plan_arm_path`) clear of the other arm at every configuration where they met so
        far, up to :data:`DETOUR_ROUNDS` times per leg, then re-timed and checked again.
        The trial that ends first (over both arms as the one re-planned), with its end.
        """
        lim = self.cell.limits
        best = None
        for x in mix:
            arm, ia = x.arm, ARMS.index(x.arm)
            legs: list[tuple[np.ndarray, np.ndarray]] = []  # filled by the first timing
            chunk = own_chunk_of(step, arm, self.cell, direct=True, shorter=False, legs=legs)
            vias: dict[int, np.ndarray] = {}
            avoid: dict[int, list[np.ndarray]] = {}
            for _ in range(DETOUR_ROUNDS * max(1, len(legs))):
                if chunk is None or not legs:
                    break
                trial = [(self._earliest(block, c), c) for c in mix if c is not x]
                trial.append((self._earliest(block, chunk), chunk))
                hit = self._violation(block, trial)
                if hit is None:
                    if best is None or _end(trial) < best[0]:
                        best = (_end(trial), trial)
                    break
                if hit.q is None:
                    break
                here, there = hit.q[6 * ia : 6 * ia + 6], hit.q[6 * (1 - ia) : 6 * (1 - ia) + 6]
                polylines = [
                    np.vstack([a, vias.get(j, np.zeros((0, 6))), b])
                    for j, (a, b) in enumerate(legs)
                ]
                dist = [_polyline_distance(here, w) for w in polylines]
                j = int(np.argmin(dist))
                if dist[j] > DETOUR_REACH or len(avoid.get(j, [])) >= DETOUR_ROUNDS:
                    break
                avoid.setdefault(j, []).append(there)
                state = self._state_at(block, trial, hit.t)
                set_scene(self.scene, state.on_table, state.held, state.openings)
                path = plan_arm_path(
                    self.scene, ia, legs[j][0], legs[j][1], avoid[j],
                    lower=lim.position_min, upper=lim.position_max,
                )  # fmt: skip
                if path is None:
                    break
                vias[j] = path[1:-1]
                chunk = own_chunk_of(step, arm, self.cell, direct=True, vias=vias, shorter=False)
        return best

    def _place_split(
        self, block: _Block, mix: list[Chunk]
    ) -> tuple[int, list[tuple[int, Chunk]]] | None:
        """One arm's chunk of ``mix`` in parts (:func:`.async_chunks.split_at_grasps`).

        The other arm's chunk (if any) at its earliest; then each part at the earliest
        after the previous one, delayed by :data:`SCAN_STEP` at a time (at most
        :data:`MAX_PART_DELAY`) until the block stays feasible: the arm goes ahead to its
        grasp and waits there, holding the object, where the whole chunk would have
        waited before it set off. The trial that ends first, with its end sample.
        """
        best, step = None, round(SCAN_STEP / DT)
        for lead in range(len(mix)):
            parts = split_at_grasps(mix[lead])
            if len(parts) < 2:
                continue
            trial = [(self._earliest(block, c), c) for c in mix if c is not mix[lead]]
            previous = None
            for part in parts:
                s0 = self._earliest(block, part)
                if previous is not None:
                    s0 = max(s0, previous[0] + previous[1].n - 1)
                for s in range(s0, s0 + round(MAX_PART_DELAY / DT) + 1, step):
                    if self._feasible(block, [*trial, (s, part)]):
                        trial.append((s, part))
                        previous = (s, part)
                        break
                else:
                    trial = None
                    break
            if trial is not None and (best is None or _end(trial) < best[0]):
                best = (_end(trial), trial)
        return best

    def _place(self, block: _Block, chunks: list[Chunk]) -> list[tuple[int, Chunk]] | None:
        """Start samples for this step's chunks inside ``block``, or None (synchronous).

        Both chunks at their earliest first; else, from the synchronous start, earlier by
        :data:`SCAN_STEP` at a time while the block stays feasible (the latest feasible
        kept). The motions were planned against each other's simultaneous motion, so the
        feasible starts lie next to the synchronous one.
        """
        sync = block.end()
        earliest = {c.arm: self._earliest(block, c) for c in chunks}

        def trial_at(shift: int) -> list[tuple[int, Chunk]]:
            return [(max(earliest[c.arm], sync + c.offset - shift), c) for c in chunks]

        most = max(sync + c.offset - earliest[c.arm] for c in chunks)
        if most <= 0:
            return None
        if self._feasible(block, trial_at(most)):
            return trial_at(most)
        best, step = None, round(SCAN_STEP / DT)
        for shift in range(step, most, step):
            trial = trial_at(shift)
            if not self._feasible(block, trial):
                break
            best = trial
        return best

    def _block_step(self, block: _Block, index: int) -> dict[str, Any]:
        if len(block.steps) == 1 and all(c.timing == "planned" for _, c in block.chunks):
            # The step as planned (a step re-timed per arm is a block of its own timelines).
            return {**block.steps[0], "index": index, "steps": [int(block.steps[0]["index"])]}
        t, q, qd, qdd, events = block.arrays()
        # The n-th grasp of an object by an arm carries out that arm's n-th move of it.
        closes: dict[tuple[str, int], list[float]] = {}
        for e in events:
            if e["action"] == "close":
                closes.setdefault((e["arm"], int(e["object"])), []).append(e["t"])
        keyed = []
        for m in (m for s in block.steps for m in s.get("moves", [])):
            times = closes.get((m["arm"], int(m["object"])), [])
            keyed.append((times.pop(0) if times else math.inf, len(keyed), m))
        moves = [m for _, _, m in sorted(keyed, key=lambda k: k[:2])]
        return {
            "index": index,
            "mode": ASYNC_MODE,
            "kind": "async",
            "plan_time_s": round(sum(float(s.get("plan_time_s", 0.0)) for s in block.steps), 6),
            "moves": moves,
            "steps": [int(s["index"]) for s in block.steps],
            "trajectory": {
                "t": [round(float(v), 6) for v in t],
                "q": q.round(6).tolist(),
                "qd": qd.round(6).tolist(),
                "qdd": qdd.round(6).tolist(),
            },
            "gripper_events": events,
        }


def make_asynchronous(
    plan: Mapping[str, Any], instance: Instance, cell: Cell, *, margin: float | None = None
) -> dict[str, Any]:
    """The ``sdar-timelines/1`` version of a synchronous plan (see the module doc).

    ``margin``: the clearance [m] the scheduled motions keep (:class:`AsyncScheduler`).
    """
    return AsyncScheduler(instance, cell, margin=margin).schedule(plan)
