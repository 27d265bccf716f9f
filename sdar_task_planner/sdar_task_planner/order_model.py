"""A fewest-actions single-arm order under the grasp-room model (guides SDAR-T's pairing).

SDAR-T peels the dependency graph greedily. With grasp room that greed costs actions:
an object placed early can take the last free grasp of a neighbour, which then has to
go through a buffer, and a buffered object can box in a goal. This module searches
the symbolic problem instead and returns a sequence of single-arm moves with the
fewest actions it finds; SDAR-T offers the dual-arm steps that follow it first.

The model (the same geometry as :mod:`.grasp_constraints`):

* every object is at its current pose (``CUR``), at its goal (``GOAL``) or in a
  buffer (``BUF``); a buffer is free space (``sample_buffers`` keeps buffers off the
  remaining goals and ``buffer_keeps_room`` off every grasp), so a buffered object
  blocks nothing and can be picked with any grasp;
* a move to the goal needs the goal footprint free of objects at their current poses
  and one grasp free at both ends (the fingers hold the object where they closed);
  from a buffer only the goal end counts;
* a move to a buffer needs one free grasp where the object is; an object at its goal
  goes to a buffer only when it blocks a grasp of an unfinished object.

The search over this model is :mod:`.order_search`; following a searched order through
a session (dual-arm steps, buffer poses, re-use) is :mod:`.order_following`.
"""

from __future__ import annotations

import copy
import functools
import math
import operator
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from .arrangement import ObjectSpec, Pose2
from .grasp_constraints import GraspRoom

CUR, GOAL, BUF = 0, 1, 2


@dataclass(frozen=True, slots=True)
class OrderMove:
    """One single-arm move of the searched order."""

    object_id: int
    to_buffer: bool
    swap_with: int | None = None


class OrderModel:
    """The symbolic grasp-room problem ``current → goal`` (all objects on the table)."""

    def __init__(
        self,
        room: GraspRoom,
        objects: Mapping[int, ObjectSpec],
        current: Mapping[int, Pose2],
        goal: Mapping[int, Pose2],
        *,
        done: Iterable[int],
        footprint: Mapping[int, Iterable[int]],
        swaps: bool = True,
    ) -> None:
        """``footprint``: unfinished id → the ids whose current footprints overlap its goal.

        ``swaps``: two-cycles may be one dual-arm swap; False models a single arm.
        """
        self.ids = sorted(goal)
        self.index = {oid: k for k, oid in enumerate(self.ids)}
        done_set = set(done)
        self.start = tuple(GOAL if oid in done_set else CUR for oid in self.ids)
        n = len(self.ids)
        self.full = [(1 << len(room.grasps(objects[oid]))) - 1 for oid in self.ids]
        self.block = [
            tuple(self.index[j] for j in footprint.get(oid, ()) if j in self.index)
            for oid in self.ids
        ]
        self.poses = poses = [(current[oid], goal[oid]) for oid in self.ids]
        # masks[k][where] = [(m, where_m, mask)]: object m at pose where_m blocks k's grasps.
        # masks[k][BUF]: stays empty unless :meth:`placed` gives k a buffer pose.
        self.masks: list[tuple[list[tuple[int, int, int]], ...]] = []
        for k, oid in enumerate(self.ids):
            spec = objects[oid]
            reach = room.reach(spec)
            per: list[list[tuple[int, int, int]]] = [[], []]
            for where in (CUR, GOAL):
                if where == CUR and self.start[k] == GOAL:
                    continue
                p = poses[k][where]
                for m in range(n):
                    if m == k:
                        continue
                    other = objects[self.ids[m]]
                    for where_m in (CUR, GOAL):
                        if where_m == CUR and self.start[m] == GOAL:
                            continue
                        q = poses[m][where_m]
                        if math.hypot(q.x - p.x, q.y - p.y) > reach + other.radius_xy:
                            continue
                        mask = room.blocked(spec, p, other, q, close=True)
                        if mask:
                            per[where].append((m, where_m, mask))
            self.masks.append((per[0], per[1], []))
        self.swaps = [
            (k, m)
            for k in range(n)
            for m in self.block[k]
            if swaps and k < m and k in self.block[m]
        ]
        self.waits = self._waits()
        self.cyclic = self._on_cycles()
        self._packed: dict[int, int] = {}
        self._forget()
        self.block_mask = [
            functools.reduce(operator.or_, (1 << m for m in b), 0) for b in self.block
        ]
        # Who each object at its goal blocks (for the "harmless move" and make-room tests).
        self.blocks_at_goal: list[list[tuple[int, int]]] = [[] for _ in range(n)]
        for k in range(n):
            for where in (CUR, GOAL):
                for m, where_m, _ in self.masks[k][where]:
                    if where_m == GOAL:
                        self.blocks_at_goal[m].append((k, where))

    def _forget(self) -> None:
        """Drop what is derived from the masks (built on first use; :meth:`placed` changes them)."""
        self._per_grasp: list[tuple[list[tuple[int, int]], list[tuple[int, int]]]] | None = None
        self._dependents: list[int] | None = None
        self._harm_masks: list[tuple[int, int, int]] | None = None
        self._by_goals: list[tuple[list[tuple[int, int]], ...]] | None = None
        self._by_goals_any: list[int] = []
        # Per state: the estimate, the boxed-in objects, the unreached count and the
        # settled state. A search asks several of them of every state it generates, and
        # its passes generate many states again.
        self._memo: dict[str, dict[tuple[int, ...], object]] = {
            "lower_bound": {},
            "hard_blocks": {},
            "unreached": {},
            "settle": {},
        }

    def _memo_of(self, name: str) -> dict[tuple[int, ...], object]:
        memo = self._memo[name]
        if len(memo) > _MEMO_SIZE:
            memo.clear()
        return memo

    def _waits(self) -> list[int]:
        """``waits[k]``: the objects that must move before k if both go straight to goal.

        A bitmask. m precedes k when m at its current pose alone keeps k from its goal (m's
        footprint on k's goal, or every grasp of k blocked at its pick or its place), or
        when k at its goal alone leaves m no grasp to go to its goal with. Other objects
        can only take more grasps, so a cycle of this relation among objects still at
        their current poses means one of them takes a buffer (an object that moves more
        than once, whatever its moves, is the only way out). A swap's two halves are left
        unrelated (a dual-arm swap lifts both before it places either).
        """
        n = len(self.ids)
        swaps = set(self.swaps)
        out = [0] * n
        for k in range(n):
            if self.start[k] == GOAL:
                continue
            blocked: tuple[dict[int, int], dict[int, int]] = ({}, {})  # by m at CUR, GOAL
            for where in (CUR, GOAL):
                for m, where_m, mask in self.masks[k][where]:
                    by = blocked[where_m]
                    by[m] = by.get(m, 0) | mask
            for m in range(n):
                if m == k or self.start[m] == GOAL or (min(k, m), max(k, m)) in swaps:
                    continue
                if m in self.block[k] or not self.full[k] & ~blocked[CUR].get(m, 0):
                    out[k] |= 1 << m  # m leaves its current pose before k arrives
                if not self.full[k] & ~blocked[GOAL].get(m, 0):
                    out[m] |= 1 << k  # k goes before m arrives at its goal
        return out

    def _on_cycles(self) -> int:
        """Bitmask of the objects on some cycle of :attr:`waits` (the others never are)."""
        n = len(self.waits)
        reach = list(self.waits)
        for m in range(n):  # transitive closure (Floyd–Warshall on bitmasks)
            bit = 1 << m
            for k in range(n):
                if reach[k] & bit:
                    reach[k] |= reach[m]
        return sum(1 << k for k in range(n) if reach[k] >> k & 1)

    def lower_bound(self, loc: tuple[int, ...]) -> int:
        """Admissible estimate of the moves left from ``loc`` (A*'s heuristic).

        One move per object not at its goal; plus the moves that objects at their goals
        force (:meth:`_boxed_in`); plus one buffer move per cycle of a set of disjoint
        cycles among the objects still at their current poses in :attr:`waits` (in each
        cycle some object must leave for a buffer before the others can go to their
        goals), packed greedily, shortest first (any disjoint set is a lower bound). An
        object that goes through a buffer for a regrasp is left out of the cycles (its
        one extra move may be the cycle's).
        """
        memo = self._memo_of("lower_bound")
        hit = memo.get(loc)
        if hit is not None:
            return hit  # type: ignore[return-value]
        cur, goal, _ = _sets(loc)
        left = len(loc) - goal.bit_count()
        forced, regrasping = self._boxed_in(loc)
        cur &= self.cyclic & ~regrasping
        packed = self._packed.get(cur)
        if packed is None:
            packed = self._packed[cur] = self._pack_cycles(cur)
        memo[loc] = out = left + packed + forced
        return out

    def _boxed_in(self, loc: tuple[int, ...]) -> tuple[int, int]:
        """Extra moves objects at their goals force, and who goes through a buffer for it.

        An object not at its goal whose every grasp at one end (where it lies, or its
        goal) is blocked by objects already at their goals cannot move until one of those
        leaves its goal and comes back: two moves. One that lies at its current pose and
        has such grasps free at each end, but none at both, goes through a buffer (one
        move more) unless one of them leaves (two). Objects elsewhere move anyway, and
        buffers block nothing. Objects with pairwise disjoint sets of blockers each cost
        that much of distinct objects; packed greedily, the two-move ones first. Returns
        the moves and the bitmask of the regrasping objects counted.
        """
        blocks = self._hard_blocks(loc)
        if not blocks:
            return 0, 0
        blocks = sorted(blocks, key=lambda b: (-b[1], b[0].bit_count()))
        used = moves = regrasping = 0
        for who, cost, k in blocks:
            if not who & used:
                used |= who
                moves += cost
                if cost == 1:
                    regrasping |= 1 << k
        return moves, regrasping

    def _hard_blocks(self, loc: tuple[int, ...]) -> tuple[tuple[int, int, int], ...]:
        """Objects not at their goals that objects at their goals box in (see below).

        ``(who, 2, k)`` when every grasp of k at one end (where it lies, or its goal) is
        blocked by the objects ``who`` at their goals: it cannot move until one of them
        leaves. ``(who, 1, k)`` when k lies at its current pose and each end has a grasp
        those leave free but no grasp is free at both: k goes through a buffer (or one
        of ``who`` leaves). Others are left out.
        """
        if self._by_goals is None:
            self._by_goals = [
                tuple(
                    [(1 << m, mask) for m, where_m, mask in self.masks[k][where] if where_m == GOAL]
                    for where in (CUR, GOAL)
                )
                for k in range(len(self.ids))
            ]
            self._by_goals_any = []
            for ends in self._by_goals:
                near = 0  # an OR: the same neighbour may block both ends
                for per in ends:
                    for bit, _ in per:
                        near |= bit
                self._by_goals_any.append(near)
            self._hard_memo: list[dict[int, tuple[int, int, int] | None]] = [{} for _ in self.ids]
        memo = self._memo_of("hard_blocks")
        hit = memo.get(loc)
        if hit is not None:
            return hit  # type: ignore[return-value]
        _, at_goal, _ = _sets(loc)
        out: list[tuple[int, int, int]] = []
        per_object = self._hard_memo
        for k, here in enumerate(loc):
            if here == GOAL:
                continue
            near = self._by_goals_any[k] & at_goal
            if not near:
                continue
            key = near << 1 | (here == CUR)  # k's answer depends on these only
            entry = per_object[k].get(key, _MISSING)
            if entry is _MISSING:
                entry = per_object[k][key] = self._hard_block(k, here, at_goal)
            if entry is not None:
                out.append(entry)
        memo[loc] = found = tuple(out)
        return found

    def _hard_block(self, k: int, here: int, at_goal: int) -> tuple[int, int, int] | None:
        """:meth:`_hard_blocks`' entry for object k lying at ``here``, or None."""
        both = every = 0
        for where in (CUR, GOAL) if here == CUR else (GOAL,):
            hard = 0  # grasps with a blocker at its goal
            who = 0
            for bit, mask in self._by_goals[k][where]:  # type: ignore[index]
                if bit & at_goal:
                    hard |= mask
                    who |= bit
            if hard and not self.full[k] & ~hard:
                return (who, 2, k)
            both |= hard
            every |= who
        if here == CUR and both and not self.full[k] & ~both:
            return (every, 1, k)
        return None

    def _grasp_blockers(self) -> list[tuple[list[tuple[int, int]], list[tuple[int, int]]]]:
        """Per object, per grasp: bitmasks of who blocks it ``(at their CUR, at their GOAL)``.

        ``[k][0][g]``: for a move from k's current pose (pick and place end together),
        ``[k][1][g]``: from a buffer (the place end).
        """
        if self._per_grasp is not None:
            return self._per_grasp
        out = []
        for k in range(len(self.ids)):
            rows = [[0, 0, 0, 0] for _ in range(self.full[k].bit_length())]
            for where in (CUR, GOAL):
                for m, where_m, mask in self.masks[k][where]:
                    if where_m == BUF:
                        continue  # a placed buffer (relaxed: blocks nothing)
                    col = 2 * (where == GOAL) + (where_m == GOAL)
                    bits = mask
                    while bits:
                        g = (bits & -bits).bit_length() - 1
                        bits &= bits - 1
                        rows[g][col] |= 1 << m
            out.append(
                (
                    [(pc | cc, pg | cg) for pc, pg, cc, cg in rows],  # from CUR: both ends
                    [(cc, cg) for _, _, cc, cg in rows],  # from a buffer: the goal end
                )
            )
        self._per_grasp = out
        return out

    def unreached(self, loc: tuple[int, ...]) -> int:
        """Objects that no sequence of goal moves alone brings home, relaxed.

        The relaxation lets an object that reaches its goal block nothing there (those
        already at their goals do block); every object it leaves out needs some buffer
        move first. A tie-break for the weighted searches: which buffer move opens most.
        """
        memo = self._memo_of("unreached")
        hit = memo.get(loc)
        if hit is not None:
            return hit  # type: ignore[return-value]
        per_grasp = self._grasp_blockers()
        dependents = self._cur_dependents()
        cur, goal, _ = _sets(loc)
        # The closure of a monotone rule (an object that reaches its goal only frees its
        # current pose), so any order of checks ends with the same objects left: a
        # worklist re-checks only those whose rule mentions a pose that was freed.
        left = queue = ((1 << len(loc)) - 1) & ~goal
        while queue:
            k = (queue & -queue).bit_length() - 1
            queue &= queue - 1
            if self.block_mask[k] & cur:
                continue
            for by_cur, by_goal in per_grasp[k][loc[k] == BUF]:
                if not (by_cur & cur or by_goal & goal):
                    break
            else:
                continue
            bit = 1 << k
            left &= ~bit
            if cur & bit:
                cur &= ~bit
                queue |= dependents[k] & left
        memo[loc] = out = left.bit_count()
        return out

    def _cur_dependents(self) -> list[int]:
        """Per object k: bitmask of the objects whose goal moves k at its current pose blocks.

        Those whose goal footprint k's current footprint overlaps, and those with a grasp k
        there blocks (:meth:`unreached` re-checks them when k leaves).
        """
        if self._dependents is not None:
            return self._dependents
        out = [0] * len(self.ids)
        for j, (from_cur, from_buf) in enumerate(self._grasp_blockers()):
            mentioned = self.block_mask[j]
            for by_cur, _ in (*from_cur, *from_buf):
                mentioned |= by_cur
            while mentioned:
                k = (mentioned & -mentioned).bit_length() - 1
                mentioned &= mentioned - 1
                out[k] |= 1 << j
        self._dependents = out
        return out

    def regrasps(self, loc: tuple[int, ...]) -> int:
        """Objects whose grasps free at their two ends (of those at goals) do not meet.

        Each goes through a buffer unless a neighbour leaves its goal: not admissible
        (one neighbour leaving can free several), so only a guide for weighted searches.
        """
        return sum(1 for _, cost, _ in self._hard_blocks(loc) if cost == 1)

    def _pack_cycles(self, nodes: int) -> int:
        count = 0
        while True:
            cycle = self._shortest_cycle(nodes)
            if not cycle:
                return count
            count += 1
            nodes &= ~cycle

    def _shortest_cycle(self, nodes: int) -> int:
        """Bitmask of a shortest cycle of :attr:`waits` within ``nodes`` (0: none)."""
        best, best_len = 0, math.inf
        rest = nodes
        while rest:
            s = (rest & -rest).bit_length() - 1
            rest &= rest - 1
            # Breadth-first from s back to s within nodes.
            parent = {s: -1}
            frontier = [s]
            depth = 0
            found = -1
            while frontier and found < 0 and depth + 1 < best_len:
                depth += 1
                nxt = []
                for u in frontier:
                    succ = self.waits[u] & nodes
                    if succ >> s & 1:
                        found = u
                        break
                    while succ:
                        v = (succ & -succ).bit_length() - 1
                        succ &= succ - 1
                        if v not in parent:
                            parent[v] = u
                            nxt.append(v)
                frontier = nxt
            if found >= 0:
                mask, u = 0, found
                while u >= 0:
                    mask |= 1 << u
                    u = parent[u]
                best, best_len = mask, depth
                if best_len <= 2:
                    return best
        return best

    def free(self, k: int, where: int, loc: tuple[int, ...]) -> int:
        """Mask of k's grasps at ``where`` free of the objects placed as in ``loc``."""
        blocked = 0
        for m, where_m, mask in self.masks[k][where]:
            if loc[m] == where_m:
                blocked |= mask
        return self.full[k] & ~blocked

    def footprint_free(self, k: int, loc: tuple[int, ...]) -> bool:
        """True when no object at its current pose overlaps k's goal."""
        return all(loc[m] != CUR for m in self.block[k])

    def to_goal_grasps(self, k: int, pick: tuple[int, ...], place: tuple[int, ...]) -> int:
        """Grasps with which k can go to its goal: free at pick time and at place time."""
        if not self.footprint_free(k, place):
            return 0
        at_goal = self.free(k, GOAL, place)
        return at_goal & self.free(k, pick[k], pick) if pick[k] != GOAL else at_goal

    def goal_move_grasps(self, k: int, loc: tuple[int, ...], cur: int) -> int:
        """``to_goal_grasps(k, loc, moved(loc, k, BUF))``, without building that state.

        ``cur``: the objects at their current poses in ``loc`` (:func:`_sets`). k's own
        place is in no mask of k (an object does not block itself), so lifting k changes
        only the footprint test.
        """
        if self.block_mask[k] & cur & ~(1 << k):
            return 0
        at_goal = self.free(k, GOAL, loc)
        return at_goal & self.free(k, loc[k], loc) if at_goal and loc[k] != GOAL else at_goal

    def harms(self, k: int, cur: int, goal: int, buf: int) -> bool:
        """True when k at its goal blocks a grasp another object still needs.

        A grasp where an object lies matters while it lies there; a goal grasp matters
        until the object is at its goal. The state as bitmasks (:func:`_sets`).
        """
        at_cur, at_goal, at_buf = self._harm_table()[k]
        return bool(at_cur & cur or at_goal & ~goal or at_buf & buf)

    def _harm_table(self) -> list[tuple[int, int, int]]:
        """Per object: who it blocks at its goal, by where they are (bitmasks, CUR/GOAL/BUF)."""
        if self._harm_masks is None:
            masks = []
            for pairs in self.blocks_at_goal:
                by = [0, 0, 0]
                for m, where in pairs:
                    by[where] |= 1 << m
                masks.append((by[0], by[1], by[2]))
            self._harm_masks = masks
        return self._harm_masks

    def placed(
        self, room: GraspRoom, objects: Mapping[int, ObjectSpec], oid: int, pose: Pose2
    ) -> OrderModel:
        """The model with ``oid``'s buffer at ``pose`` instead of in free space.

        While ``oid`` is in its buffer it blocks the grasps it reaches into there, and it
        can be taken out only with a grasp its neighbours leave free (the check of a
        buffer the motion layer found against the order, :func:`buffer_keeps_order`).
        """
        out = copy.copy(self)
        out._forget()
        k = self.index[oid]
        spec = objects[oid]
        # Copied where the buffer adds to them only (a few neighbours of 20-40 objects).
        out.masks = list(self.masks)
        out.blocks_at_goal = list(self.blocks_at_goal)
        own_masks: set[int] = set()
        own_blocks: set[int] = set()

        def masks_of(i: int) -> tuple[list[tuple[int, int, int]], ...]:
            if i not in own_masks:
                own_masks.add(i)
                out.masks[i] = tuple(list(per) for per in self.masks[i])
            return out.masks[i]

        def blocks_of(i: int) -> list[tuple[int, int]]:
            if i not in own_blocks:
                own_blocks.add(i)
                out.blocks_at_goal[i] = list(self.blocks_at_goal[i])
            return out.blocks_at_goal[i]

        reach = room.reach(spec)
        for m, other_id in enumerate(self.ids):
            if m == k:
                continue
            other = objects[other_id]
            for where_m in (CUR, GOAL):
                if where_m == CUR and self.start[m] == GOAL:
                    continue
                q = self.poses[m][where_m]
                d = math.hypot(q.x - pose.x, q.y - pose.y)
                if d <= room.reach(other) + spec.radius_xy:
                    mask = room.blocked(other, q, spec, pose, close=True)
                    if mask:
                        masks_of(m)[where_m].append((k, BUF, mask))
                if d <= reach + other.radius_xy:
                    mask = room.blocked(spec, pose, other, q, close=True)
                    if mask:
                        masks_of(k)[BUF].append((m, where_m, mask))
                        if where_m == GOAL:
                            blocks_of(m).append((k, BUF))
        return out

    def moves(
        self, loc: tuple[int, ...]
    ) -> list[tuple[OrderMove | tuple[OrderMove, OrderMove], tuple[int, ...]]]:
        """Legal single-arm moves from ``loc`` and the states they lead to."""
        out = []
        sets = _sets(loc)
        for k, here in enumerate(loc):
            if here != GOAL and self.goal_move_grasps(k, loc, sets[0]):
                out.append((OrderMove(self.ids[k], False), moved(loc, k, GOAL)))
            if here == CUR and self.free(k, CUR, loc):
                out.append((OrderMove(self.ids[k], True), moved(loc, k, BUF)))
            elif here == GOAL and self.free(k, GOAL, loc) and self.harms(k, *sets):
                out.append((OrderMove(self.ids[k], True), moved(loc, k, BUF)))
        # Two-cycles: both lifted, placed crosswise (a dual-arm swap, no buffer).
        for k, m in self.swaps:
            if loc[k] == CUR and loc[m] == CUR and self.footprint_free(k, moved(loc, m, BUF)):
                a = OrderMove(self.ids[k], False, self.ids[m])
                b = OrderMove(self.ids[m], False, self.ids[k])
                if self.footprint_free(m, moved(loc, k, BUF)) and self.pair_ok(a, b, loc):
                    out.append(((a, b), moved(moved(loc, k, GOAL), m, GOAL)))
        return out

    def settle(self, loc: tuple[int, ...]) -> tuple[tuple[int, ...], tuple[OrderMove, ...]]:
        """Apply harmless goal moves until none is left (the state and those moves)."""
        memo = self._memo_of("settle")
        hit = memo.get(loc)
        if hit is not None:
            return hit  # type: ignore[return-value]
        origin = loc
        applied: list[OrderMove] = []
        cur, goal, buf = _sets(loc)
        harm = self._harm_table()
        changed = True
        while changed:
            changed = False
            for k, here in enumerate(loc):
                if here == GOAL:
                    continue
                at_cur, at_goal, at_buf = harm[k]  # harms(), inline: the hottest loop
                if at_cur & cur or at_goal & ~goal or at_buf & buf:
                    continue
                if self.goal_move_grasps(k, loc, cur):
                    loc = moved(loc, k, GOAL)
                    bit = 1 << k
                    cur, goal, buf = cur & ~bit, goal | bit, buf & ~bit
                    applied.append(OrderMove(self.ids[k], False))
                    changed = True
        memo[origin] = out = (loc, tuple(applied))
        return out

    def separation(self, a: int, b: int) -> float:
        """Smallest distance [m] between a's and b's current and goal points."""
        pa, pb = self.poses[self.index[a]], self.poses[self.index[b]]
        return min(math.hypot(p.x - q.x, p.y - q.y) for p in pa for q in pb)

    def pair_ok(self, a: OrderMove, b: OrderMove, loc: tuple[int, ...]) -> bool:
        """True when a and b can be one synchronous step from ``loc``.

        Both objects are lifted before either is placed: the grasps are taken with both
        on the table, the placements see both lifted and the other one placed.
        """
        ka, kb = self.index[a.object_id], self.index[b.object_id]
        place = moved(moved(loc, ka, BUF), kb, BUF)
        dest = {ka: BUF if a.to_buffer else GOAL, kb: BUF if b.to_buffer else GOAL}
        for k, other in ((ka, kb), (kb, ka)):
            seen = moved(place, other, dest[other])
            if dest[k] == GOAL:
                if not self.to_goal_grasps(k, loc, seen):
                    return False
            elif not self.free(k, loc[k], loc):
                return False
        return True


def _sets(loc: tuple[int, ...]) -> tuple[int, int, int]:
    """Bitmasks of the objects at their current poses, at their goals, in buffers."""
    key = _SETS_MEMO.get(loc)
    if key is None:
        out = [0, 0, 0]
        for k, v in enumerate(loc):
            out[v] |= 1 << k
        key = (out[CUR], out[GOAL], out[BUF])
        if len(_SETS_MEMO) > 100_000:
            _SETS_MEMO.clear()
        _SETS_MEMO[loc] = key
    return key


_SETS_MEMO: dict[tuple[int, ...], tuple[int, int, int]] = {}  # memo of _sets
_MEMO_SIZE = 200_000  # states per OrderModel memo (cleared when full)
_MISSING = object()


def moved(loc: tuple[int, ...], k: int, value: int) -> tuple[int, ...]:
    """``loc`` with object k at ``value`` (``CUR``, ``GOAL`` or ``BUF``)."""
    return (*loc[:k], value, *loc[k + 1 :])


def legal(model: OrderModel, loc: tuple[int, ...], moves: list[OrderMove]) -> bool:
    """True when ``moves`` can be done one after the other from ``loc`` (swaps together)."""
    k = 0
    while k < len(moves):
        move = moves[k]
        i = model.index[move.object_id]
        if move.swap_with is not None:
            if k + 1 >= len(moves) or moves[k + 1].object_id != move.swap_with:
                return False
            if not model.pair_ok(move, moves[k + 1], loc):
                return False
            loc = moved(moved(loc, i, GOAL), model.index[move.swap_with], GOAL)
            k += 2
            continue
        after = after_move(model, loc, move)
        if after is None:
            return False
        loc = after
        k += 1
    return True


def after_move(model: OrderModel, loc: tuple[int, ...], move: OrderMove) -> tuple[int, ...] | None:
    """The state after one single-arm ``move`` from ``loc``; None when it is not legal."""
    i = model.index[move.object_id]
    if move.to_buffer:
        if loc[i] == BUF or not model.free(i, loc[i], loc):
            return None
        return moved(loc, i, BUF)
    if loc[i] == GOAL or not model.goal_move_grasps(i, loc, _sets(loc)[0]):
        return None
    return moved(loc, i, GOAL)
