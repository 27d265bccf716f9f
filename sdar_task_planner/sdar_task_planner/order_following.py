"""Following a searched order through a Rearrange session.

The dual-arm steps that follow the order (:func:`next_steps`), whether a step or a real
buffer pose keeps its action count (:func:`keeps_count`, :func:`buffer_keeps_order`),
and the order per table remembered across steps (:func:`plan_order`): a table that
followed it takes what is left of it instead of a new search.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from .arrangement import ObjectSpec, Pose2
from .grasp_constraints import GraspRoom
from .order_model import BUF, CUR, GOAL, OrderModel, OrderMove, legal, moved
from .order_search import ORDER_BUDGET, search_order
from .step_schedule import flatten, scheduled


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
            after = moved(
                moved(loc, model.index[a.object_id], BUF if a.to_buffer else GOAL),
                model.index[b.object_id],
                BUF if b.to_buffer else GOAL,
            )
            keeps = legal(model, after, rest)
            if not keeps and researched < research:
                # Another order may keep the count from there: search once more.
                researched += 1
                again = search_order(
                    model, budget=research_budget, start=after, bound=len(order) - 1, quick=True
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
    again = search_order(model, budget=budget, start=after, bound=bound, quick=True)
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
        after = moved(after, k, BUF if to_buffer else GOAL)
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
    budget: int = ORDER_BUDGET,
) -> tuple[OrderModel, tuple[int, ...], list[OrderMove], bool] | None:
    """The searched order from ``current`` (model, its state, moves, optimal in the model).

    Answers are remembered for the states the order passes through while it moves
    objects straight to their goals; a table that followed the last order with buffer
    moves too takes what is left of it, when that is still legal with the buffers where
    they are. A session that follows its order searches again only where it left it.
    The order comes as its fewest dual-arm steps do it (:mod:`.step_schedule`).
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
    steps = scheduled(model, model.start, order)  # the same moves, the fewest steps
    if steps is not None:
        order = flatten(steps)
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
        loc = moved(loc, i, GOAL)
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
