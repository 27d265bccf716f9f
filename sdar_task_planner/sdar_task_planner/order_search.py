"""The fewest-actions order search over the grasp-room model (:mod:`.order_model`).

SDAR-T peels the dependency graph greedily. With grasp room that greed costs actions:
an object placed early can take the last free grasp of a neighbour, which then has to
go through a buffer, and a buffered object can box in a goal. This module searches
the symbolic problem instead and returns a sequence of single-arm moves with the
fewest actions it finds; SDAR-T offers the dual-arm steps that follow it first
(:mod:`.order_following`).

Search: A* on the action count with an admissible ``h``
(:meth:`OrderModel.lower_bound`: objects not at their goal, a buffer per disjoint cycle
of objects waiting for each other, two moves per object boxed in by objects at their
goals), ties broken towards deeper nodes; greedy and weighted passes order their
frontier by less cautious guides. A move to the goal that blocks no grasp of any other
object is applied at once (it commutes with every other move and only frees space), so
the search branches only where moves interfere. A node budget bounds the time; on a
budget overrun the search returns None and SDAR-T keeps its own ranking.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Iterable, Mapping
from typing import NamedTuple

from .arrangement import ObjectSpec, Pose2
from .grasp_constraints import GraspRoom
from .order_model import GOAL, OrderModel, OrderMove

# Nodes per search (SDAR-T's default ``order_budget``).
ORDER_BUDGET = 6000


def search_order(
    model: OrderModel,
    *,
    budget: int = ORDER_BUDGET,
    start: tuple[int, ...] | None = None,
    bound: float = math.inf,
    exact_only: bool = False,
    quick: bool = False,
) -> tuple[list[OrderMove], bool] | None:
    """Fewest single-arm moves found to bring every object to its goal.

    Greedy best-first first (weight 16), once with each guide of :data:`_GUIDES`,
    sharing ``budget`` nodes (pure greedy, ``budget`` nodes, if none finds an order):
    the shortest is an upper bound. When it is within
    :data:`CLOSE_GAP` of A*'s estimate or at most :data:`EXACT_UP_TO` objects are left
    to move, A* below it, ``budget`` nodes: its answer, or the greedy one when A*
    exhausts the space below, is optimal in the model (``(moves, True)``). Otherwise (and
    when A* runs out) the weighted passes of :data:`_PASSES` in turn, each pruned below
    the best order so far and given at most a quarter of another ``budget`` nodes they
    share (``(best, False)``). None when nothing was found.
    ``start``: another state of the model to search from (default its own); ``bound``:
    only orders of fewer moves are of interest; ``exact_only``: A* alone (None unless
    it proves an optimum); ``quick``: one greedy guide and no weighted passes (the
    re-searches that ask whether a step keeps the count, several per step), with
    ``budget`` scaled down above :data:`QUICK_FULL_UP_TO` objects left.
    """
    origin = model.start if start is None else start
    if exact_only:
        found = _astar(model, budget, 1.0, origin, bound=bound).found
        return (found, True) if found is not None else None
    if quick:
        # Nodes cost about in proportion to the objects left: the same work per re-search.
        left_to_move = sum(1 for v in model.settle(origin)[0] if v != GOAL)
        budget = max(50, budget * QUICK_FULL_UP_TO // max(QUICK_FULL_UP_TO, left_to_move))
    best: list[OrderMove] | None = None
    for guide in ("regrasp",) if quick else _GUIDES:
        cap = bound if best is None else len(best)
        share = budget if quick else max(budget // len(_GUIDES), 1)
        found = _astar(model, share, 16.0, origin, bound=cap, guide=guide).found
        if found is not None:
            best = found
    if best is None and not quick:
        best = _astar(model, budget, 1000.0, origin, bound=bound, guide="regrasp").found
    settled, head = model.settle(origin)
    estimate = len(head) + model.lower_bound(settled)
    if best is not None and len(best) <= estimate:
        return best, True
    left_to_move = sum(1 for v in settled if v != GOAL)
    if best is None or len(best) - estimate <= CLOSE_GAP or left_to_move <= EXACT_UP_TO:
        cap = bound if best is None else len(best)
        exact = _astar(model, budget, 1.0, origin, bound=cap)
        if exact.found is not None:
            return exact.found, True
        if exact.exhausted and best is not None:
            return best, True
    left = 0 if quick else budget
    for w, guide in _PASSES:
        if left <= 0:
            break
        cap = bound if best is None else len(best)
        passed = _astar(model, min(left, budget // 4), w, origin, bound=cap, guide=guide)
        left -= passed.expanded
        if passed.found is not None:
            best = passed.found
    return (best, False) if best is not None else None


# A* runs only when the greedy order is at most this many moves above its estimate: a
# wider gap needs more nodes than any budget here (R40: estimate 43, greedy 104).
CLOSE_GAP = 4
# ... or when at most this many objects are left to move: within 6 000 nodes A* proves
# most such tables (R20 of scale: 24 actions in 5 945 nodes, where the greedy and
# weighted passes stop at 25-26; at 16 it was not run there).
EXACT_UP_TO = 20
# A quick re-search gets its full budget up to this many objects left, less above.
QUICK_FULL_UP_TO = 16


class _Search(NamedTuple):
    """What one :func:`_astar` run found.

    Attributes:
        found: the order, None when none was found within the budget.
        expanded: nodes expanded.
        exhausted: no order shorter than the bound exists (weight 1) or none was left.
        lower: (A* proper, weight 1 with the admissible ``h``) no order from the origin
            has fewer moves: the order's length, or, when the budget ran out, the largest
            of the smallest ``g + h`` on the frontier at each expansion (the frontier
            always holds a node of an optimal order with its optimal ``g``), so more
            budget never lowers it; None for the weighted and guided searches.
    """

    found: list[OrderMove] | None
    expanded: int
    exhausted: bool
    lower: float | None


def _astar(
    model: OrderModel,
    budget: int,
    weight: float,
    origin: tuple[int, ...],
    *,
    bound: float = math.inf,
    guide: str = "bound",
) -> _Search:
    """A* (weighted by ``weight``) from ``origin`` for an order shorter than ``bound``.

    ``guide`` (:data:`_GUIDES`) orders the frontier; the bound prunes with the
    admissible estimate whatever the guide. See :class:`_Search` for the answer.
    """
    start, head = model.settle(origin)
    tie = itertools.count()
    h = model.lower_bound
    order_by, tie_break = _GUIDES[guide](model)
    exact = weight == 1.0 and guide == "bound"  # A* proper: ordered by g + h
    if len(head) + h(start) >= bound:
        return _Search(None, 0, True, bound if exact else None)
    frontier = [(weight * order_by(start), 0, 0, next(tie), start)]
    parent: dict[tuple[int, ...], tuple[tuple[int, ...] | None, list[OrderMove]]] = {
        start: (None, head)
    }
    cost = {start: 0}
    expanded = 0
    least = 0.0  # the largest frontier minimum so far (A* proper)
    while frontier:
        f, _, neg_g, _, loc = heapq.heappop(frontier)
        g = -neg_g
        if g > cost.get(loc, math.inf):
            continue
        least = max(least, f)
        if all(v == GOAL for v in loc):
            order = _unwind(parent, loc)
            return _Search(order, expanded, False, len(order) if exact else None)
        expanded += 1
        if expanded > budget:
            # An optimum not below ``bound`` may have lost its nodes to the pruning, but
            # then the bound is at most the optimum.
            lower = min(bound, len(head) + least) if exact else None
            return _Search(None, expanded, False, lower)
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
                if guide != "bound":  # (a bound method is a new object each time: no `is`)
                    estimate = order_by(nxt)
                heapq.heappush(
                    frontier, (g2 + weight * estimate, tie_break(nxt), -g2, next(tie), nxt)
                )
    return _Search(None, expanded, weight == 1.0, bound if exact else None)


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


def single_arm_search(
    room: GraspRoom,
    objects: Mapping[int, ObjectSpec],
    start: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    *,
    done: Iterable[int],
    footprint: Mapping[int, Iterable[int]],
    budget: int = 5000,
    swaps: bool = False,
) -> tuple[int | None, int | None]:
    """Fewest actions of one arm alone with grasp room (``swaps``: of two arms), and a bound.

    The reference the footprint-only optimum (``n + |MFVS|``) understates on packed
    tables: there an object can need a buffer because of its neighbours' fingers' room,
    not its footprint. Exact in this module's model (buffers in free space, A* with an
    admissible heuristic); None when A* did not finish within ``budget`` nodes (an upper
    bound from a weighted search would flatter a plan compared with it). Second, the
    fewest actions A* proved necessary: the optimum when found, else the largest of its
    frontier minima of ``g + h`` (:class:`_Search`: no order has fewer actions, so a plan
    within 10 % of it is within 10 % of the optimum). Both None when no order exists.
    With ``swaps`` two-cycles may also be one dual-arm swap (two arms do nothing else a
    single arm could not in this model): a lower bound on a dual-arm plan's actions, and
    half of it on its steps (a step moves at most two objects).
    """
    model = OrderModel(room, objects, start, goal, done=done, footprint=footprint, swaps=swaps)
    result = _astar(model, budget, 1.0, model.start)
    if result.exhausted:
        return None, None
    optimum = len(result.found) if result.found is not None else None
    return optimum, int(result.lower) if result.lower is not None else None
