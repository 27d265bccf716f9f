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

Search: A* on the action count with an admissible ``h`` (:meth:`OrderModel.lower_bound`:
objects not at their goal, a buffer per disjoint cycle of objects waiting for each
other, two moves per object boxed in by objects at their goals), ties broken towards
deeper nodes; greedy and weighted passes order their frontier by less cautious guides. A move to the goal that blocks no grasp of any other
object is applied at once (it commutes with every other move and only frees space), so
the search branches only where moves interfere. A node budget bounds the time; on a
budget overrun the search returns None and SDAR-T keeps its own ranking.
"""

from __future__ import annotations

import copy
import heapq
import itertools
import math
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
        self._per_grasp: list[tuple[list[tuple[int, int]], list[tuple[int, int]]]] | None = None
        self._harm_masks: list[tuple[int, int, int]] | None = None
        self._by_goals: list[tuple[list[tuple[int, int]], ...]] | None = None
        self._by_goals_any: list[int] = []
        self.block_mask = [sum(1 << m for m in b) for b in self.block]
        # Who each object at its goal blocks (for the "harmless move" and make-room tests).
        self.blocks_at_goal: list[list[tuple[int, int]]] = [[] for _ in range(n)]
        for k in range(n):
            for where in (CUR, GOAL):
                for m, where_m, _ in self.masks[k][where]:
                    if where_m == GOAL:
                        self.blocks_at_goal[m].append((k, where))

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

        One move per object not at its goal, plus one buffer move per cycle of a set of
        disjoint cycles among the objects still at their current poses in :attr:`waits`:
        in each cycle some object must leave for a buffer before the others can go to
        their goals. The cycles are packed greedily, shortest first (any disjoint set is a
        lower bound).
        """
        cur = 0
        left = 0
        for k, v in enumerate(loc):
            if v != GOAL:
                left += 1
                if v == CUR:
                    cur |= 1 << k
        cur &= self.cyclic
        packed = self._packed.get(cur)
        if packed is None:
            packed = self._packed[cur] = self._pack_cycles(cur)
        return left + packed + 2 * self._stuck(loc)

    def _stuck(self, loc: tuple[int, ...]) -> int:
        """Objects at their goals that must leave and come back: a disjoint-set count.

        An object not at its goal whose every grasp where it lies (or every grasp at its
        goal) is blocked by some object already at its goal cannot move until one of those
        leaves its goal (a buffer move and a goal move again; objects elsewhere move
        anyway, and buffers block nothing). Such objects with pairwise disjoint sets of
        blockers each cost two moves of distinct objects.
        """
        blockers = [who for who, _ in self._hard_blocks(loc) if who]
        if not blockers:
            return 0
        blockers.sort(key=int.bit_count)
        used, count = 0, 0
        for who in blockers:
            if not who & used:
                used |= who
                count += 1
        return count

    def _hard_blocks(self, loc: tuple[int, ...]) -> list[tuple[int, int]]:
        """Per object not at its goal: who at their goals block it, and how (see below).

        ``(who, 0)`` when every grasp at one end (where it lies, or its goal) is blocked by
        the objects ``who`` at their goals: it cannot move until one of them leaves.
        ``(0, 1 << k)`` when each end has a grasp those leave free but no grasp is free
        at both: k goes through a buffer (or one of them leaves). Others are left out.
        """
        if self._by_goals is None:
            self._by_goals = [
                tuple(
                    [(1 << m, mask) for m, where_m, mask in self.masks[k][where] if where_m == GOAL]
                    for where in (CUR, GOAL)
                )
                for k in range(len(self.ids))
            ]
            self._by_goals_any = [
                sum(bit for per in ends for bit, _ in per) for ends in self._by_goals
            ]
        _, at_goal, _ = _sets(loc)
        out: list[tuple[int, int]] = []
        for k, here in enumerate(loc):
            if here == GOAL or not self._by_goals_any[k] & at_goal:
                continue
            both = 0
            for where in (CUR, GOAL) if here == CUR else (GOAL,):
                hard = 0  # grasps with a blocker at its goal
                who = 0
                for bit, mask in self._by_goals[k][where]:
                    if bit & at_goal:
                        hard |= mask
                        who |= bit
                if hard and not self.full[k] & ~hard:
                    out.append((who, 0))
                    break
                both |= hard
            else:
                if here == CUR and both and not self.full[k] & ~both:
                    out.append((0, 1 << k))
        return out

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
        per_grasp = self._grasp_blockers()
        cur, goal, _ = _sets(loc)
        left = [k for k, v in enumerate(loc) if v != GOAL]
        changed = True
        while changed and left:
            changed = False
            still = []
            for k in left:
                if self.block_mask[k] & cur:
                    still.append(k)
                    continue
                for by_cur, by_goal in per_grasp[k][loc[k] == BUF]:
                    if not (by_cur & cur or by_goal & goal):
                        break
                else:
                    still.append(k)
                    continue
                cur &= ~(1 << k)
                changed = True
            left = still
        return len(left)

    def regrasps(self, loc: tuple[int, ...]) -> int:
        """Objects whose grasps free at their two ends (of those at goals) do not meet.

        Each goes through a buffer unless a neighbour leaves its goal: not admissible
        (one neighbour leaving can free several), so only a guide for weighted searches.
        """
        return sum(1 for _, own in self._hard_blocks(loc) if own)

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

    def harms(self, k: int, loc: tuple[int, ...]) -> bool:
        """True when k at its goal blocks a grasp another object still needs.

        A grasp where an object lies matters while it lies there; a goal grasp matters
        until the object is at its goal.
        """
        return self._harms(k, *_sets(loc))

    def _harms(self, k: int, cur: int, goal: int, buf: int) -> bool:
        """:meth:`harms` with the state as bitmasks (:func:`_sets`)."""
        if self._harm_masks is None:
            masks = []
            for pairs in self.blocks_at_goal:
                by = [0, 0, 0]
                for m, where in pairs:
                    by[where] |= 1 << m
                masks.append(tuple(by))
            self._harm_masks = masks
        at_cur, at_goal, at_buf = self._harm_masks[k]
        return bool(at_cur & cur or at_goal & ~goal or at_buf & buf)

    def placed(
        self, room: GraspRoom, objects: Mapping[int, ObjectSpec], oid: int, pose: Pose2
    ) -> OrderModel:
        """The model with ``oid``'s buffer at ``pose`` instead of in free space.

        While ``oid`` is in its buffer it blocks the grasps it reaches into there, and it
        can be taken out only with a grasp its neighbours leave free (the check of a
        buffer the motion layer found against the order, :func:`buffer_keeps_order`).
        """
        out = copy.copy(self)
        out._per_grasp = None
        out._harm_masks = None
        out._by_goals = None
        k = self.index[oid]
        spec = objects[oid]
        out.masks = [tuple(list(per) for per in m) for m in self.masks]
        out.blocks_at_goal = [list(b) for b in self.blocks_at_goal]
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
                        out.masks[m][where_m].append((k, BUF, mask))
                if d <= reach + other.radius_xy:
                    mask = room.blocked(spec, pose, other, q, close=True)
                    if mask:
                        out.masks[k][BUF].append((m, where_m, mask))
                        if where_m == GOAL:
                            out.blocks_at_goal[m].append((k, BUF))
        return out

    def moves(
        self, loc: tuple[int, ...]
    ) -> list[tuple[OrderMove | tuple[OrderMove, OrderMove], tuple[int, ...]]]:
        """Legal single-arm moves from ``loc`` and the states they lead to."""
        out = []
        for k, here in enumerate(loc):
            if here != GOAL and self.to_goal_grasps(k, loc, _with(loc, k, BUF)):
                out.append((OrderMove(self.ids[k], False), _with(loc, k, GOAL)))
            if here == CUR and self.free(k, CUR, loc):
                out.append((OrderMove(self.ids[k], True), _with(loc, k, BUF)))
            elif here == GOAL and self.free(k, GOAL, loc) and self.harms(k, loc):
                out.append((OrderMove(self.ids[k], True), _with(loc, k, BUF)))
        # Two-cycles: both lifted, placed crosswise (a dual-arm swap, no buffer).
        for k, m in self.swaps:
            if loc[k] == CUR and loc[m] == CUR and self.footprint_free(k, _with(loc, m, BUF)):
                a = OrderMove(self.ids[k], False, self.ids[m])
                b = OrderMove(self.ids[m], False, self.ids[k])
                if self.footprint_free(m, _with(loc, k, BUF)) and self.pair_ok(a, b, loc):
                    out.append(((a, b), _with(_with(loc, k, GOAL), m, GOAL)))
        return out

    def settle(self, loc: tuple[int, ...]) -> tuple[tuple[int, ...], list[OrderMove]]:
        """Apply harmless goal moves until none is left."""
        applied: list[OrderMove] = []
        cur, goal, buf = _sets(loc)
        changed = True
        while changed:
            changed = False
            for k, here in enumerate(loc):
                if (
                    here != GOAL
                    and not self._harms(k, cur, goal, buf)
                    and self.to_goal_grasps(k, loc, _with(loc, k, BUF))
                ):
                    loc = _with(loc, k, GOAL)
                    bit = 1 << k
                    cur, goal, buf = cur & ~bit, goal | bit, buf & ~bit
                    applied.append(OrderMove(self.ids[k], False))
                    changed = True
        return loc, applied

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
        place = _with(_with(loc, ka, BUF), kb, BUF)
        dest = {ka: BUF if a.to_buffer else GOAL, kb: BUF if b.to_buffer else GOAL}
        for k, other in ((ka, kb), (kb, ka)):
            seen = _with(place, other, dest[other])
            if dest[k] == GOAL:
                if not self.to_goal_grasps(k, loc, seen):
                    return False
            elif not self.free(k, loc[k], loc):
                return False
        return True


def _sets(loc: tuple[int, ...]) -> tuple[int, int, int]:
    """Bitmasks of the objects at their current poses, at their goals, in buffers."""
    out = [0, 0, 0]
    for k, v in enumerate(loc):
        out[v] |= 1 << k
    return out[CUR], out[GOAL], out[BUF]


def _with(loc: tuple[int, ...], k: int, value: int) -> tuple[int, ...]:
    return (*loc[:k], value, *loc[k + 1 :])


def search_order(
    model: OrderModel,
    *,
    budget: int = 3000,
    start: tuple[int, ...] | None = None,
    bound: float = math.inf,
    exact_only: bool = False,
) -> tuple[list[OrderMove], bool] | None:
    """Fewest single-arm moves found to bring every object to its goal.

    Greedy best-first first (weight 16, then pure greedy if that runs out), once with
    each guide of :data:`_GUIDES`: the shortest is an upper bound. When it is within :data:`CLOSE_GAP` of A*'s estimate or at most
    :data:`EXACT_UP_TO` objects are left to move, A* below it, ``budget``
    nodes: its answer, or the greedy one when A* exhausts the space below, is optimal
    in the model (``(moves, True)``). Otherwise (and when A* runs out) the weighted
    passes of :data:`_PASSES` in turn, each pruned below the best order so far and
    given at most a quarter of another ``budget`` nodes they share (``(best, False)``). None when nothing was found.
    ``start``: another state of the model to search from (default its own); ``bound``:
    only orders of fewer moves are of interest; ``exact_only``: A* alone (None unless
    it proves an optimum).
    """
    origin = model.start if start is None else start
    if exact_only:
        found, _, _ = _astar(model, budget, 1.0, origin, bound=bound)
        return (found, True) if found is not None else None
    best: list[OrderMove] | None = None
    for guide in _GUIDES:
        for w in (16.0, 1000.0):
            cap = bound if best is None else len(best)
            found, _, _ = _astar(model, budget, w, origin, bound=cap, guide=guide)
            if found is not None:
                best = found
                break
    settled, head = model.settle(origin)
    estimate = len(head) + model.lower_bound(settled)
    if best is not None and len(best) <= estimate:
        return best, True
    left_to_move = sum(1 for v in settled if v != GOAL)
    if best is None or len(best) - estimate <= CLOSE_GAP or left_to_move <= EXACT_UP_TO:
        cap = bound if best is None else len(best)
        found, _, exhausted = _astar(model, budget, 1.0, origin, bound=cap)
        if found is not None:
            return found, True
        if exhausted and best is not None:
            return best, True
    left = budget
    for w, guide in _PASSES:
        if left <= 0:
            break
        cap = bound if best is None else len(best)
        found, used, _ = _astar(model, min(left, budget // 4), w, origin, bound=cap, guide=guide)
        left -= used
        if found is not None:
            best = found
    return (best, False) if best is not None else None


# A* runs only when the greedy order is at most this many moves above its estimate: a
# wider gap needs more nodes than any budget here (R40: estimate 43, greedy 104).
CLOSE_GAP = 4
# ... or when at most this many objects are left to move (A* proves most such tables).
EXACT_UP_TO = 16


def _astar(
    model: OrderModel,
    budget: int,
    weight: float,
    origin: tuple[int, ...],
    *,
    bound: float = math.inf,
    guide: str = "bound",
) -> tuple[list[OrderMove] | None, int, bool]:
    """A* (weighted by ``weight``) from ``origin`` for an order shorter than ``bound``.

    ``guide`` (:data:`_GUIDES`) orders the frontier; the bound prunes with the
    admissible estimate whatever the guide. Returns the order (None: none within
    ``budget`` expanded nodes), the nodes expanded and whether the search space below
    ``bound`` was exhausted.
    """
    start, head = model.settle(origin)
    tie = itertools.count()
    h = model.lower_bound
    order_by, tie_break = _GUIDES[guide](model)
    if len(head) + h(start) >= bound:
        return None, 0, True
    frontier = [(weight * order_by(start), 0, 0, next(tie), start)]
    parent: dict[tuple[int, ...], tuple[tuple[int, ...] | None, list[OrderMove]]] = {
        start: (None, head)
    }
    cost = {start: 0}
    expanded = 0
    while frontier:
        _, _, neg_g, _, loc = heapq.heappop(frontier)
        g = -neg_g
        if g > cost.get(loc, math.inf):
            continue
        if all(v == GOAL for v in loc):
            return _unwind(parent, loc), expanded, False
        expanded += 1
        if expanded > budget:
            return None, expanded, False
        for move, stepped in model.moves(loc):
            nxt, forced = model.settle(stepped)
            done = list(move) if isinstance(move, tuple) else [move]
            g2 = g + len(done) + len(forced)
            if g2 < cost.get(nxt, math.inf):
                estimate = h(nxt)
                if len(head) + g2 + estimate >= bound:
                    continue
                cost[nxt] = g2
                parent[nxt] = (loc, [*done, *forced])
                if order_by is not h:
                    estimate = order_by(nxt)
                heapq.heappush(
                    frontier, (g2 + weight * estimate, tie_break(nxt), -g2, next(tie), nxt)
                )
    return None, expanded, weight == 1.0


# The bounded weighted passes after the greedy ones: weight 1.5 found the shortest
# orders on scale and dense tables (weight 4 rarely beat the greedy order), each guide
# once, then 1.2.
_PASSES = [(w, guide) for w in (1.5, 1.2) for guide in ("regrasp", "open", "bound")]


def _no_tie(_loc: tuple[int, ...]) -> int:
    return 0


def _bound_guide(model: OrderModel):
    return model.lower_bound, _no_tie


def _regrasp_guide(model: OrderModel):
    return (lambda loc: model.lower_bound(loc) + model.regrasps(loc)), model.unreached


def _open_guide(model: OrderModel):
    return (lambda loc: model.lower_bound(loc) + model.unreached(loc)), model.unreached


# How a search orders its frontier: by the admissible estimate alone; plus the objects
# that need a buffer for a regrasp (ties: fewest left unreached); plus the objects goal
# moves alone do not reach. No one of them is best on every table (the order search
# tries them all).
_GUIDES = {"bound": _bound_guide, "regrasp": _regrasp_guide, "open": _open_guide}


def _unwind(parent, loc) -> list[OrderMove]:
    out: list[OrderMove] = []
    while loc is not None:
        prev, moves = parent[loc]
        out[:0] = moves
        loc = prev
    return out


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
            loc = _with(_with(loc, i, GOAL), model.index[move.swap_with], GOAL)
            k += 2
            continue
        if move.to_buffer:
            if loc[i] == BUF or not model.free(i, loc[i], loc):
                return False
            loc = _with(loc, i, BUF)
        else:
            if loc[i] == GOAL or not model.to_goal_grasps(i, loc, _with(loc, i, BUF)):
                return False
            loc = _with(loc, i, GOAL)
        k += 1
    return True


def next_steps(
    model: OrderModel,
    loc: tuple[int, ...],
    order: list[OrderMove],
    *,
    lookahead: int = 8,
    separation: float = 0.15,
    research: int = 3,
    research_budget: int = 500,
) -> list[tuple[OrderMove, OrderMove | None, bool]]:
    """The dual-arm steps that follow ``order`` from ``loc``, best first.

    ``(a, b, keeps)``: pairs of the next ``lookahead`` moves that can share a synchronous
    step, ``keeps`` when the rest of the order stays legal after them (the step keeps its
    action count); those first; among equals, pairs whose start and goal points stand
    ``separation`` [m] apart first (two arms reaching into one spot collide), then
    nearer moves before later ones; last the first move alone (``b`` None). A pair
    that breaks the order gets ``keeps`` anyway when a search from after it (at most
    ``research`` of them, ``research_budget`` nodes each) finds as few actions in all.
    """
    head = order[:lookahead]
    if head and head[0].swap_with is not None:
        return [(head[0], head[1], True)]
    ranked: list[tuple[tuple[int, int], tuple[OrderMove, OrderMove | None, bool]]] = []
    researched = 0
    for i, a in enumerate(head):
        if a.swap_with is not None:
            continue
        for j in range(i + 1, len(head)):
            b = head[j]
            if b.object_id == a.object_id:
                break  # a's next move: not in the same step
            if b.swap_with is not None or not model.pair_ok(a, b, loc):
                continue
            rest = [m for n, m in enumerate(order) if n not in (i, j)]
            after = _with(
                _with(loc, model.index[a.object_id], BUF if a.to_buffer else GOAL),
                model.index[b.object_id],
                BUF if b.to_buffer else GOAL,
            )
            keeps = legal(model, after, rest)
            if not keeps and researched < research:
                # Another order may keep the count from there: search once more.
                researched += 1
                again = search_order(
                    model, budget=research_budget, start=after, bound=len(order) - 1
                )
                keeps = again is not None and 2 + len(again[0]) <= len(order)
            apart = model.separation(a.object_id, b.object_id) >= separation
            ranked.append(((0 if keeps else 1, 0 if apart else 1, i + j), (a, b, keeps)))
    ranked.sort(key=lambda item: item[0])
    out = [pair for _, pair in ranked]
    if head:
        out.append((head[0], None, True))
    return out


def keeps_count(
    model: OrderModel,
    loc: tuple[int, ...],
    order: list[OrderMove],
    step: Iterable[tuple[int, bool]],
    *,
    budget: int = 0,
) -> bool:
    """True when ``step`` (``(object id, to buffer)`` moves of one step) costs no action.

    The step takes the place of each object's next move in ``order`` (a move straight to
    the goal also stands in for a buffer move and the goal move after it; a buffer move
    where the order goes to the goal stands in for nothing); it keeps the
    count when what is left of the order is still legal after it, or, with ``budget``,
    when a search from after it finds as few actions in all.
    """
    moves = list(step)
    stepped = _after_step(model, loc, order, moves)
    if stepped is None:
        return False
    after, rest = stepped
    if legal(model, after, rest):
        return True
    if budget <= 0:
        return False
    bound = len(order) - len(moves) + 1
    again = search_order(model, budget=budget, start=after, bound=bound)
    return again is not None and len(moves) + len(again[0]) <= len(order)


def _after_step(
    model: OrderModel,
    loc: tuple[int, ...],
    order: list[OrderMove],
    moves: list[tuple[int, bool]],
) -> tuple[tuple[int, ...], list[OrderMove]] | None:
    """The state after ``moves`` and what is left of ``order``; None when they cost actions."""
    after = loc
    rest = list(order)
    for oid, to_buffer in moves:
        k = model.index[oid]
        if (to_buffer and loc[k] == BUF) or (not to_buffer and loc[k] == GOAL):
            return None
        after = _with(after, k, BUF if to_buffer else GOAL)
        mine = [n for n, m in enumerate(rest) if m.object_id == oid]
        if not mine or rest[mine[0]].swap_with is not None:
            return None
        first_to_buffer = rest[mine[0]].to_buffer
        if to_buffer:
            drop = mine[:1] if first_to_buffer else []  # an extra buffer move replaces none
        else:
            drop = mine[:2] if first_to_buffer else mine[:1]
        rest = [m for n, m in enumerate(rest) if n not in drop]
    if len(moves) + len(rest) > len(order):
        return None
    return after, rest


def buffer_keeps_order(
    room: GraspRoom,
    objects: Mapping[int, ObjectSpec],
    order: OrderState,
    step: Iterable[tuple[int, bool]],
    oid: int,
    pose: Pose2,
) -> bool:
    """True when ``step`` with ``oid``'s buffer at ``pose`` keeps ``order``'s action count.

    The order counts on a buffer being free space; a real buffer pose can take the last
    free grasp of an object the order moves later, or leave ``oid`` itself boxed in.
    """
    model, loc, moves = order.model, order.loc, order.moves
    stepped = _after_step(model, loc, moves, list(step))
    if stepped is None:
        return False
    after, rest = stepped
    return legal(model.placed(room, objects, oid, pose), after, rest)


@dataclass(frozen=True, slots=True)
class OrderState:
    """A searched order from one table: its model, the table's state in it, the moves."""

    model: OrderModel
    loc: tuple[int, ...]
    moves: list[OrderMove]


_CACHE: dict[tuple, tuple[OrderModel, tuple[int, ...], list[OrderMove], bool]] = {}
# The last answer per table (objects and goals): a table that followed it needs no search.
_LAST: dict[tuple, tuple[OrderModel, tuple[int, ...], list[OrderMove], bool]] = {}
_CACHE_SIZE = 64


def plan_order(
    room: GraspRoom,
    objects: Mapping[int, ObjectSpec],
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    *,
    done: Iterable[int],
    footprint: Mapping[int, Iterable[int]],
    budget: int = 3000,
) -> tuple[OrderModel, tuple[int, ...], list[OrderMove], bool] | None:
    """The searched order from ``current`` (model, its state, moves, optimal in the model).

    Answers are remembered for the states the order passes through while it moves
    objects straight to their goals; a table that followed the last order with buffer
    moves too takes what is left of it, when that is still legal with the buffers where
    they are. A session that follows its order searches again only where it left it.
    """
    done = frozenset(done)
    key = _key(room, objects, current, goal, done)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    model = OrderModel(room, objects, current, goal, done=done, footprint=footprint)
    base = _base_key(room, objects, goal)
    rest = _followed(model, current, _LAST.get(base))
    if rest is not None:
        order, optimal = rest, False
    else:
        found = search_order(model, budget=budget)
        if found is None:
            return None
        order, optimal = found
    answer = (model, model.start, order, optimal)
    _remember(key, answer)
    _LAST[base] = answer
    if len(_LAST) > _CACHE_SIZE:
        _LAST.pop(next(iter(_LAST)))
    loc, poses, finished = model.start, dict(current), set(done)
    for k, move in enumerate(order):
        if move.to_buffer:
            break
        i = model.index[move.object_id]
        loc = _with(loc, i, GOAL)
        poses[move.object_id] = goal[move.object_id]
        finished.add(move.object_id)
        if move.swap_with is not None and order[k - 1].object_id != move.swap_with:
            continue  # the first half of a swap: no state to remember in between
        rest = order[k + 1 :]
        _remember(
            _key(room, objects, poses, goal, frozenset(finished)), (model, loc, rest, optimal)
        )
    return answer


def _followed(
    model: OrderModel,
    current: Mapping[int, Pose2],
    last: tuple[OrderModel, tuple[int, ...], list[OrderMove], bool] | None,
) -> list[OrderMove] | None:
    """What is left of the last order on this table, if the table followed it.

    The objects that reached their goals since drop their moves up to their goal move,
    those that went to a buffer drop that buffer move; the rest must still be legal in
    ``model``, the table as it is now (the buffers where they really are). None when
    the table did something else (then the order is searched again).
    """
    if last is None:
        return None
    before, loc, order, _ = last
    rest = list(order)
    for k, oid in enumerate(before.ids):
        now = model.start[model.index[oid]]
        was = loc[k]
        if now == GOAL and was == GOAL:
            continue
        if (
            was == CUR
            and now == CUR
            and current[oid].close_to(before.poses[k][0], position_tol=1e-3, angle_tol=1e-2)
        ):
            continue
        mine = [n for n, m in enumerate(rest) if m.object_id == oid]
        if not mine or rest[mine[0]].swap_with is not None:
            return None
        if now == GOAL:
            goal_moves = [n for n in mine if not rest[n].to_buffer]
            if not goal_moves:
                return None
            drop = {n for n in mine if n <= goal_moves[0]}
        elif rest[mine[0]].to_buffer:
            drop = {mine[0]}
        else:
            return None  # moved, but not where the order sent it
        rest = [m for n, m in enumerate(rest) if n not in drop]
    if not legal(model, model.start, rest):
        return None
    return rest


def _base_key(room, objects, goal) -> tuple:
    return (id(room), tuple((oid, objects[oid], goal[oid]) for oid in sorted(goal)))


def _key(room, objects, current, goal, done) -> tuple:
    return (
        id(room),
        done,
        tuple((oid, objects[oid], current[oid], goal[oid]) for oid in sorted(goal)),
    )


def _remember(key: tuple, answer) -> None:
    if len(_CACHE) >= _CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = answer


def single_arm_reference(
    room: GraspRoom,
    objects: Mapping[int, ObjectSpec],
    start: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    *,
    done: Iterable[int],
    footprint: Mapping[int, Iterable[int]],
    budget: int = 5000,
) -> int | None:
    """Fewest actions of one arm alone with grasp room.

    The reference the footprint-only optimum (``n + |MFVS|``) understates on packed
    tables: there an object can need a buffer because of its neighbours' fingers' room,
    not its footprint. Exact in this module's model (buffers in free space, A* with an
    admissible heuristic); None when A* did not finish within ``budget`` nodes (an upper
    bound from a weighted search would flatter a plan compared with it).
    """
    model = OrderModel(room, objects, start, goal, done=done, footprint=footprint, swaps=False)
    found = search_order(model, budget=budget, exact_only=True)
    return len(found[0]) if found is not None else None
