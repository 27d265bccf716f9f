"""Which moves of a searched order share a dual-arm step: the fewest steps for its moves.

The order search (:mod:`.order_search`) counts actions: one arm, one move after the
other. Two arms do two moves per step when the moves can be one synchronous step
(:meth:`.OrderModel.pair_ok`: both objects lifted before either is placed). Pairing
the order's moves as they come leaves chains of single steps where one move waits
for the one before it (on packed tables often three or four at the end). This module
searches the interleavings of the same moves instead (each object's own moves keep
their order) for the fewest steps: a greedy dive (pairs first), then A* over how far
each object has got, one or two moves per step, estimate half the moves left; among
as many steps, fewer pairs whose objects come close (two arms reaching into one spot).
Each step of the dive keeps the rest of the order legal in its own sequence, so the
dive meets no dead end. The action count does not change: the moves are the order's.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Sequence

from .order_model import BUF, GOAL, OrderModel, OrderMove, after_move, legal, moved

Step = tuple[OrderMove, OrderMove | None]

# Expanded states per search of a schedule (the dive, then A*): the dive takes about one
# per step. A* only for orders of up to EXACT_UP_TO moves: above, 400 states cost
# 0.3-0.8 s and rarely close the gap (M20-dense, R30, R40: the dive's count stays).
SCHEDULE_BUDGET = 400
EXACT_UP_TO = 30
# Orders longer than this keep their own sequence (SDAR-T pairs the moves as they come):
# on R40 (56 moves) the schedule's sequence met buffers that broke the order by 30
# actions where the searched sequence lost 12 (81 against 65 actions, 42 against 35
# steps); up to 30 moves it saved steps everywhere measured (dense: 78 -> 73).
SCHEDULE_UP_TO = 30
SEPARATION = 0.15  # [m] a pair's objects this far apart count as apart (next_steps' rule)


def schedule(
    model: OrderModel,
    loc: tuple[int, ...],
    order: Sequence[OrderMove],
    *,
    budget: int = SCHEDULE_BUDGET,
) -> list[Step] | None:
    """The fewest steps found that do ``order``'s moves from ``loc``; None if none found.

    First a greedy dive (pairs first, ``budget`` states), then, for at most
    :data:`EXACT_UP_TO` moves, A* below its step count (``budget`` states more): A*'s
    answer when it finishes, else the dive's. Each step
    is ``(a, b)`` (b None: one arm) in an order the moves are legal one after the other
    too (a swap's halves: the swap), so the flattened steps (:func:`flatten`) are again
    a legal order of the same length.
    """
    if not order:
        return []
    objs: list[int] = []
    queues: dict[int, list[OrderMove]] = {}
    for move in order:
        k = model.index[move.object_id]
        if k not in queues:
            objs.append(k)
            queues[k] = []
        queues[k].append(move)
    slot = {k: i for i, k in enumerate(objs)}
    seen: dict[int, int] = {}
    indexed = []  # (move, its object's slot, its place among that object's moves)
    for move in order:
        i = slot[model.index[move.object_id]]
        indexed.append((move, i, seen.get(i, 0)))
        seen[i] = seen.get(i, 0) + 1
    problem = (model, objs, queues, slot, indexed)
    dive = _search(problem, loc, budget, greedy=True, bound=len(order) + 1)
    if dive is not None and len(dive) == -(-len(order) // 2):
        return dive  # two moves in every step but an odd one: no fewer
    if len(order) > EXACT_UP_TO:
        return dive
    exact = _search(problem, loc, budget, greedy=False, bound=len(dive) if dive else len(order) + 1)
    return exact if exact is not None else dive


def _search(problem, loc, budget: int, *, greedy: bool, bound: int) -> list[Step] | None:
    """Best-first over how far each object has got: A* (``greedy``: moves left only).

    Returns a schedule of fewer than ``bound`` steps, None when none is found within
    ``budget`` expanded states.
    """
    model, objs, queues, slot, indexed = problem
    total = len(indexed)
    start = (0,) * len(objs)
    tie = itertools.count()
    frontier = [(0, 0, 0, next(tie), start, loc, 0)]
    best: dict[tuple[int, ...], tuple[int, int]] = {start: (0, 0)}
    parent: dict[tuple[int, ...], tuple[tuple[int, ...], Step] | None] = {start: None}
    expanded = 0
    while frontier:
        _, close, _, _, prog, here, steps = heapq.heappop(frontier)
        if best.get(prog, (steps, close)) < (steps, close):
            continue
        if sum(prog) == total:
            return _unwind(parent, prog)
        # The dive keeps the moves left legal in the order's own sequence, so it meets
        # no dead end (A* may leave that sequence). Checked when a state comes up: the
        # state, so the answer, is the same whichever way the search got there.
        if greedy and steps and not legal(model, here, [m for m, i, j in indexed if j >= prog[i]]):
            continue
        expanded += 1
        if expanded > budget:
            return None
        for step, after, near in _steps(model, here, objs, queues, prog, slot):
            nxt = list(prog)
            for move in step:
                if move is not None:
                    nxt[slot[model.index[move.object_id]]] += 1
            key = tuple(nxt)
            cost = (steps + 1, close + near)
            left = total - sum(key)
            f = cost[0] + -(-left // 2)
            if f >= bound or cost >= best.get(key, (total + 1, 0)):
                continue
            best[key] = cost
            parent[key] = (prog, step)
            first = left if greedy else f
            heapq.heappush(frontier, (first, cost[1], -sum(key), next(tie), key, after, cost[0]))
    return None


def _steps(model, loc, objs, queues, prog, slot):
    """The steps from ``prog``: ``(step, state after, 1 if a pair whose objects come close)``."""
    nexts = [queues[k][prog[i]] for i, k in enumerate(objs) if prog[i] < len(queues[k])]
    singles: list[tuple[OrderMove, tuple[int, ...]]] = []
    for move in nexts:
        if move.swap_with is not None:
            other = model.index[move.swap_with]
            if move.object_id > move.swap_with or other not in slot:
                continue
            j = slot[other]
            if prog[j] >= len(queues[other]) or queues[other][prog[j]].swap_with != move.object_id:
                continue
            partner = queues[other][prog[j]]
            if model.pair_ok(move, partner, loc):
                after = moved(moved(loc, model.index[move.object_id], GOAL), other, GOAL)
                yield (move, partner), after, 0
            continue
        after = after_move(model, loc, move)
        if after is not None:
            singles.append((move, after))
    seen: set[frozenset[int]] = set()
    for a, after_a in singles:
        for b in nexts:
            if b.object_id == a.object_id or b.swap_with is not None:
                continue
            pair = frozenset((a.object_id, b.object_id))
            if pair in seen:
                continue
            after = after_move(model, after_a, b)
            if after is None or not model.pair_ok(a, b, loc):
                continue
            seen.add(pair)
            near = model.separation(a.object_id, b.object_id) < SEPARATION
            yield (a, b), after, int(near)
    for a, after_a in singles:
        yield (a, None), after_a, 0


def _unwind(parent, prog) -> list[Step]:
    out: list[Step] = []
    while parent[prog] is not None:
        prog, step = parent[prog]
        out.append(step)
    return out[::-1]


def flatten(steps: Sequence[Step]) -> list[OrderMove]:
    """The order the steps do, one move after the other."""
    return [m for step in steps for m in step if m is not None]


# Schedules found, per (model, state, moves left): a session that follows its schedule
# finds the rest of it here at every step instead of searching again.
_SCHEDULES: dict[tuple, tuple[OrderModel, list[Step]]] = {}
_SCHEDULES_SIZE = 512


def scheduled(
    model: OrderModel, loc: tuple[int, ...], order: Sequence[OrderMove]
) -> list[Step] | None:
    """:func:`schedule`, remembered with every rest of it (what the steps leave to do).

    Remembered under ``order`` and under the order the steps do (:func:`flatten`). None
    for an order of more than :data:`SCHEDULE_UP_TO` moves (it keeps its sequence).
    """
    if len(order) > SCHEDULE_UP_TO:
        return None
    key = (id(model), loc, tuple(order))
    hit = _SCHEDULES.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    steps = schedule(model, loc, order)
    if steps is None:
        return None
    if len(_SCHEDULES) > _SCHEDULES_SIZE:
        _SCHEDULES.clear()
    _SCHEDULES[key] = (model, steps)
    rest = flatten(steps)
    _SCHEDULES[(id(model), loc, tuple(rest))] = (model, steps)  # the order it answers
    for n, step in enumerate(steps):
        for move in step:
            if move is not None:
                k = model.index[move.object_id]
                loc = moved(loc, k, BUF if move.to_buffer else GOAL)
        rest = rest[sum(m is not None for m in step) :]
        _SCHEDULES[(id(model), loc, tuple(rest))] = (model, steps[n + 1 :])
    return steps
