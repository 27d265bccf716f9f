"""The fewest-actions order search under the grasp-room model, and SDAR-T following it."""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np
import pytest
from sdar_task_planner.arrangement import Instance, ObjectSpec, Pose2, Shape
from sdar_task_planner.bounds import compute_bounds
from sdar_task_planner.generators import GeneratorOptions, generate
from sdar_task_planner.order_following import buffer_keeps_order
from sdar_task_planner.order_model import GOAL, OrderModel, OrderMove, legal
from sdar_task_planner.order_search import (
    search_order,
    single_arm_search,
)
from sdar_task_planner.sdar_t import TaskPlannerOptions, dependency_graph, order_from_moves
from sdar_task_planner.task_only import plan_task_only

REPO = Path(__file__).resolve().parents[2]


def _model(room, cell, objects, start, goal) -> OrderModel:
    opts = TaskPlannerOptions(margin=cell.tabletop.clearance, grasp_room=room)
    graph = dependency_graph(objects, start, goal, opts)
    return OrderModel(room, objects, start, goal, done=graph.done, footprint=graph.successors)


def _fewest_by_bfs(model: OrderModel) -> int | None:
    """Breadth-first over every legal move (swaps as two moves), no shortcuts."""
    start = model.start
    seen = {start: 0}
    queue = deque([start])
    while queue:
        loc = queue.popleft()
        if all(v == GOAL for v in loc):
            return seen[loc]
        for move, nxt in model.moves(loc):
            cost = seen[loc] + (2 if isinstance(move, tuple) else 1)
            if nxt not in seen or cost < seen[nxt]:
                seen[nxt] = cost
                queue.append(nxt)
    return None


def test_a_two_cycle_is_one_swap_without_buffer(room, cell):
    objects = {
        0: ObjectSpec(0, Shape.BOX, (0.04, 0.04, 0.05)),
        1: ObjectSpec(1, Shape.BOX, (0.04, 0.04, 0.05)),
    }
    start = {0: Pose2(-0.1, 0.0, 0.0), 1: Pose2(0.1, 0.0, 0.0)}
    goal = {0: start[1], 1: start[0]}
    model = _model(room, cell, objects, start, goal)
    order, optimal = search_order(model)
    assert optimal and [m.object_id for m in order] == [0, 1]
    assert not any(m.to_buffer for m in order) and order[0].swap_with == 1
    # The references: one arm needs a buffer (3 actions), two arms swap (2).
    graph = dependency_graph(objects, start, goal, TaskPlannerOptions(margin=0.01))
    ref = {"done": graph.done, "footprint": graph.successors}
    assert single_arm_search(room, objects, start, goal, **ref)[0] == 3
    assert single_arm_search(room, objects, start, goal, **ref, swaps=True)[0] == 2
    opts = TaskPlannerOptions(margin=cell.tabletop.clearance, grasp_room=room)
    res = plan_task_only(Instance("swap", "S", objects, start, goal), cell.tabletop, options=opts)
    assert res.success and res.actions == 2 and res.buffer_moves == 0
    assert [s.kind for s in res.steps] == ["swap"]


@pytest.mark.parametrize("seed", range(6))
def test_search_finds_the_fewest_moves_of_exhaustive_search(room, cell, seed):
    # Small packed tables: the A* with its eager harmless moves against plain BFS.
    inst = generate("R", 6, seed, cell.tabletop, room=room)
    model = _model(room, cell, inst.objects, inst.start, inst.goal)
    found = search_order(model)
    assert found is not None
    order, optimal = found
    assert optimal
    assert legal(model, model.start, order)
    assert len(order) == _fewest_by_bfs(model)
    # A*'s estimate never exceeds what is left (admissible), here from the start.
    assert model.lower_bound(model.start) <= len(order)


def _cost_to_go(model: OrderModel) -> dict[tuple[int, ...], float]:
    """Fewest moves left from every state reachable from the start (Bellman–Ford)."""
    edges: dict[tuple[int, ...], list[tuple[int, tuple[int, ...]]]] = {}
    queue = deque([model.start])
    while queue:
        loc = queue.popleft()
        if loc in edges:
            continue
        edges[loc] = [(2 if isinstance(m, tuple) else 1, nxt) for m, nxt in model.moves(loc)]
        queue.extend(nxt for _, nxt in edges[loc] if nxt not in edges)
    left = {loc: 0.0 if all(v == GOAL for v in loc) else float("inf") for loc in edges}
    changed = True
    while changed:
        changed = False
        for loc, out in edges.items():
            best = min((c + left[n] for c, n in out), default=float("inf"))
            if best < left[loc]:
                left[loc], changed = best, True
    return left


@pytest.mark.parametrize("category", "RM")
@pytest.mark.parametrize("seed", range(3))
def test_the_estimate_never_exceeds_the_moves_left_from_any_state(room, cell, category, seed):
    # Packed tables, where objects at their goals box others in (the estimate's
    # "must leave and come back" and "regrasp through a buffer" terms): admissible
    # everywhere, or A* is not exact.
    options = GeneratorOptions(density=1.0, packed=True, jitter=0.0)
    inst = generate(category, 7, seed, cell.tabletop, options, room=room)
    model = _model(room, cell, inst.objects, inst.start, inst.goal)
    left = _cost_to_go(model)
    assert any(model._boxed_in(loc)[1] for loc in left)  # the regrasp term is exercised
    for loc, moves_left in left.items():
        assert model.lower_bound(loc) <= moves_left, loc


def test_the_estimate_counts_a_buffer_per_cycle_of_objects_that_wait_for_each_other(room, cell):
    # A 3-cycle of footprints: one object must take a buffer; the estimate knows it.
    objects, start, goal = _boxed_three_cycle(0.01)
    model = _model(room, cell, objects, start, goal)
    order, optimal = search_order(model)
    assert optimal and len(order) == 4
    assert model.lower_bound(model.start) == 4


@pytest.mark.parametrize("category", "RSDM")
@pytest.mark.parametrize("n", [6, 8])
def test_task_plans_need_no_more_actions_than_one_arm_alone(room, cell, category, n):
    inst = generate(category, n, 0, cell.tabletop, room=room)
    opts = TaskPlannerOptions(margin=cell.tabletop.clearance, grasp_room=room)
    res = plan_task_only(inst, cell.tabletop, options=opts, rng=np.random.default_rng(0))
    assert res.success, res.message
    graph = dependency_graph(inst.objects, inst.start, inst.goal, opts)
    assert res.actions <= compute_bounds(graph).single_arm_actions


@pytest.mark.parametrize(("category", "n"), [("R", 8), ("R", 12), ("M", 12)])
def test_packed_tables_need_no_more_actions_than_one_arm_with_grasp_room(room, cell, category, n):
    # The densest tables the generator packs: boxed-in objects, buffers forced by the
    # fingers' room. SDAR-T's plan stays within the single-arm optimum of that model.
    packed = GeneratorOptions(density=1.0, packed=True, jitter=0.0)
    inst = generate(category, n, 0, cell.tabletop, packed, room=room)
    opts = TaskPlannerOptions(margin=cell.tabletop.clearance, grasp_room=room)
    graph = dependency_graph(inst.objects, inst.start, inst.goal, opts)
    reference = single_arm_search(
        room, inst.objects, inst.start, inst.goal, done=graph.done, footprint=graph.successors
    )[0]
    assert reference is not None and reference > compute_bounds(graph).single_arm_actions
    res = plan_task_only(inst, cell.tabletop, options=opts, rng=np.random.default_rng(0))
    assert res.success, res.message
    assert res.actions <= reference


def test_a_search_out_of_budget_still_proves_how_many_actions_are_needed(room, cell):
    # A packed table: A* finds the optimum with its budget; with a few nodes it finds
    # none but proves a bound between the admissible estimate and that optimum.
    packed = GeneratorOptions(density=1.0, packed=True, jitter=0.0)
    inst = generate("R", 12, 0, cell.tabletop, packed, room=room)
    opts = TaskPlannerOptions(margin=cell.tabletop.clearance, grasp_room=room)
    graph = dependency_graph(inst.objects, inst.start, inst.goal, opts)
    ref = {"done": graph.done, "footprint": graph.successors}
    optimum, least = single_arm_search(room, inst.objects, inst.start, inst.goal, **ref)
    assert optimum is not None and least == optimum
    model = OrderModel(room, inst.objects, inst.start, inst.goal, **ref)
    settled, head = model.settle(model.start)
    estimate = len(head) + model.lower_bound(settled)
    assert estimate < optimum  # so the bound below has room to be more than the estimate
    previous = estimate
    for budget in (1, 10, 100):
        found, least = single_arm_search(
            room, inst.objects, inst.start, inst.goal, **ref, budget=budget
        )
        assert found is None and previous <= least <= optimum
        previous = least
    assert least > estimate  # the search proved more than its first estimate


def _boxed_three_cycle(gap: float):
    """A 3-cycle in a row; a finished neighbour ``gap`` beside object 2's goal (+y)."""
    objects = {i: ObjectSpec(i, Shape.BOX, (0.05, 0.05, 0.06)) for i in range(4)}
    start = {i: Pose2(x, 0.0, 0.0) for i, x in enumerate((-0.12, 0.0, 0.12))}
    start[3] = Pose2(-0.12, 0.05 + gap, 0.0)
    goal = {0: start[1], 1: start[2], 2: start[0], 3: start[3]}
    return objects, start, goal


def test_a_buffer_pose_that_takes_a_later_grasp_breaks_the_order(room, cell):
    # The order buffers 0, then places 2 where 0 stood: its grasps across y are taken by
    # the finished neighbour, so a buffer 1 cm beside that spot (-x) leaves it none.
    objects, start, goal = _boxed_three_cycle(0.01)
    opts = TaskPlannerOptions(margin=cell.tabletop.clearance, grasp_room=room)
    model = _model(room, cell, objects, start, goal)
    order, _ = search_order(model)
    assert [(m.object_id, m.to_buffer) for m in order] == [
        (0, True),
        (2, False),
        (1, False),
        (0, False),
    ]
    state = order_from_moves(objects, start, goal, order, opts)
    step = [(0, True)]
    assert buffer_keeps_order(room, objects, state, step, 0, Pose2(0.0, 0.3, 0.0))
    beside = Pose2(goal[2].x - 0.06, 0.0, 0.0)
    assert not buffer_keeps_order(room, objects, state, step, 0, beside)
    # A step that is not the order's next move keeps nothing, whatever the pose.
    assert not buffer_keeps_order(room, objects, state, [(1, True)], 1, Pose2(0.0, 0.3, 0.0))


def test_an_order_sent_over_ros_is_rebuilt_or_refused_naming_the_problem(room, cell):
    objects, start, goal = _boxed_three_cycle(0.01)
    opts = TaskPlannerOptions(margin=cell.tabletop.clearance, grasp_room=room)
    order, _ = search_order(_model(room, cell, objects, start, goal))
    state = order_from_moves(objects, start, goal, order, opts)
    assert state.moves == order and legal(state.model, state.loc, state.moves)
    with pytest.raises(ValueError, match=r"unknown object\(s\) \[7\]"):
        order_from_moves(objects, start, goal, [*order, OrderMove(7, False)], opts)
    # 2 straight to its goal while 0 still stands there: not a legal order.
    with pytest.raises(ValueError, match="cannot be done one after the other"):
        order_from_moves(objects, start, goal, [OrderMove(2, False), *order], opts)
    with pytest.raises(ValueError, match="grasp-room model"):
        order_from_moves(objects, start, goal, order, TaskPlannerOptions())
