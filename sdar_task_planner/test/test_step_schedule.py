"""Which moves of the searched order share a dual-arm step: the fewest steps, same moves."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from sdar_task_planner.generators import GeneratorOptions, generate
from sdar_task_planner.order_model import BUF, GOAL, OrderModel, legal, moved
from sdar_task_planner.order_search import search_order
from sdar_task_planner.sdar_t import TaskPlannerOptions, dependency_graph
from sdar_task_planner.step_schedule import flatten, schedule
from sdar_task_planner.task_only import plan_task_only

REPO = Path(__file__).resolve().parents[2]
PACKED = GeneratorOptions(density=1.0, packed=True, jitter=0.0)


def _model(room, cell, inst) -> OrderModel:
    opts = TaskPlannerOptions(margin=cell.tabletop.clearance, grasp_room=room)
    graph = dependency_graph(inst.objects, inst.start, inst.goal, opts)
    return OrderModel(
        room, inst.objects, inst.start, inst.goal, done=graph.done, footprint=graph.successors
    )


def _in_order_steps(model, loc, order) -> int:
    """Steps when each step pairs the order's next move with the first later one it can."""
    order, steps = list(order), 0
    while order:
        a, rest, after = order[0], order[1:], None
        if a.swap_with is not None:
            rest = order[2:]
            after = moved(
                moved(loc, model.index[a.object_id], GOAL), model.index[a.swap_with], GOAL
            )
        for j, b in enumerate(order[1:], 1):
            if after is not None or b.object_id == a.object_id:
                break
            if b.swap_with is None and model.pair_ok(a, b, loc):
                both = moved(loc, model.index[a.object_id], BUF if a.to_buffer else GOAL)
                both = moved(both, model.index[b.object_id], BUF if b.to_buffer else GOAL)
                if legal(model, both, order[1:j] + order[j + 1 :]):
                    after, rest = both, order[1:j] + order[j + 1 :]
        if after is None:
            after = moved(loc, model.index[a.object_id], BUF if a.to_buffer else GOAL)
        loc, order, steps = after, rest, steps + 1
    return steps


def test_the_schedule_pairs_the_orders_moves_into_the_fewest_steps(room, cell):
    # A packed table whose order, paired move by move as it comes, takes 7 steps for
    # its 10 moves: one after the other where a move waits for the one before it.
    inst = generate("R", 7, 1, cell.tabletop, PACKED, room=room)
    model = _model(room, cell, inst)
    order, _ = search_order(model)
    assert len(order) == 10 and _in_order_steps(model, model.start, order) == 7
    steps = schedule(model, model.start, order)
    assert steps is not None and len(steps) == 5  # two moves in every step
    done = flatten(steps)
    # The same moves, each object's in the same order, legal one after the other ...
    assert Counter(done) == Counter(order)
    for oid in {m.object_id for m in order}:
        assert [m for m in done if m.object_id == oid] == [m for m in order if m.object_id == oid]
    assert legal(model, model.start, done)
    # ... and each pair one synchronous step (both lifted before either is placed).
    loc = model.start
    for a, b in steps:
        assert b is not None and model.pair_ok(a, b, loc)
        for m in (a, b):
            loc = moved(loc, model.index[m.object_id], BUF if m.to_buffer else GOAL)
    assert all(v == GOAL for v in loc)


@pytest.mark.parametrize(("category", "n", "seed"), [("R", 8, 0), ("R", 10, 2), ("M", 10, 3)])
def test_sdar_t_takes_as_few_steps_as_the_schedule(room, cell, category, n, seed):
    # Packed tables where SDAR-T took one or two steps more than this before (7, 8, 8
    # steps). Where the buffers SDAR-T finds block more than the model's free space, a
    # table may need a step more than its first schedule (R7-s1: 6 for 5).
    inst = generate(category, n, seed, cell.tabletop, PACKED, room=room)
    model = _model(room, cell, inst)
    order, _ = search_order(model)
    fewest = len(schedule(model, model.start, order))
    assert fewest < _in_order_steps(model, model.start, order)
    opts = TaskPlannerOptions(margin=cell.tabletop.clearance, grasp_room=room)
    res = plan_task_only(inst, cell.tabletop, options=opts, rng=np.random.default_rng(0))
    assert res.success, res.message
    assert res.actions == len(order) and len(res.steps) == fewest


def test_a_schedule_over_budget_is_none_and_an_empty_order_needs_no_step(room, cell):
    inst = generate("M", 10, 3, cell.tabletop, PACKED, room=room)
    model = _model(room, cell, inst)
    order, _ = search_order(model)
    assert schedule(model, model.start, order, budget=0) is None
    assert schedule(model, model.start, []) == []


def test_a_long_order_keeps_its_own_sequence(room, cell):
    from sdar_task_planner.step_schedule import SCHEDULE_UP_TO, scheduled

    inst = generate("R", 30, 0, cell.tabletop, room=room)
    model = _model(room, cell, inst)
    order, _ = search_order(model)
    assert len(order) > SCHEDULE_UP_TO
    assert schedule(model, model.start, order) is not None  # it could, but is not asked
    assert scheduled(model, model.start, order) is None
