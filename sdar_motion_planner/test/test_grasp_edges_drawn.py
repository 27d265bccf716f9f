"""Grasp-room edges in the pictures and markers: the planner's own, drawn apart and dashed."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.patches import FancyArrowPatch
from sdar_motion_planner.figures import _draw, write_plan_figures
from sdar_motion_planner.markers import MarkerKind, SceneState, scene_markers
from sdar_motion_planner.scene_drawing import (
    CYCLE_COLOURS,
    EDGE_COLOUR,
    ROOM_EDGE_COLOUR,
    dependency_edges,
    room_only_edges,
)
from sdar_task_planner.dependency_graph import strongly_connected_components
from sdar_task_planner.generators import generate
from sdar_task_planner.grasp_constraints import GraspRoom
from sdar_task_planner.sdar_t import ArmState, TaskPlannerOptions, plan_next_step
from small_plans import small_plan


@pytest.fixture(scope="module")
def room(cell):
    return GraspRoom(cell)


@pytest.fixture(scope="module")
def crowded(cell):
    """A 12-object mixed instance whose start has grasp-room edges (checked below)."""
    return generate("M", 12, 1, cell.tabletop)


def _dashed_arrows(ax) -> list[FancyArrowPatch]:
    arrows = [p for p in ax.patches if isinstance(p, FancyArrowPatch)]
    return [p for p in arrows if p.get_linestyle() in ("--", "dashed")]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_drawn_graph_is_the_one_sdar_t_plans_with(cell, room, seed):
    """Footprint edges, grasp-room edges and make-room objects as SDAR-T's first step has them
    (what a plan's ``metrics.grasp_dependencies`` records)."""
    instance = generate("M", 12, seed, cell.tabletop)
    margin = cell.tabletop.clearance
    options = TaskPlannerOptions(margin=margin, grasp_room=room)
    planned = plan_next_step(
        instance.objects, instance.start, instance.goal, ArmState(), ArmState(), options
    ).graph
    graph, cycles = dependency_edges(
        instance.objects, instance.start, instance.goal, margin=margin, grasp_room=room
    )
    assert graph.edges() == planned.edges()
    assert graph.grasp_edges() == planned.grasp_edges()
    assert graph.make_room == planned.make_room
    # Cycles over both kinds of edge, as the planner classifies the graph.
    reference = strongly_connected_components(planned.nodes, planned.all_successors())
    assert sorted(cycles) == sorted(c for c in reference if len(c) > 1)


def test_markers_draw_grasp_room_edges_dashed_with_heads_apart_from_footprint_arrows(
    cell, room, crowded
):
    instance = crowded
    margin = cell.tabletop.clearance
    graph, cycles = dependency_edges(
        instance.objects, instance.start, instance.goal, margin=margin, grasp_room=room
    )
    room_edges = room_only_edges(graph)
    assert room_edges, "the fixture needs grasp-room edges that are not footprint edges"
    markers = scene_markers(
        SceneState(instance.objects, instance.start, instance.goal, margin=margin, grasp_room=room)
    )
    by_ns: dict[str, list] = {}
    for m in markers:
        by_ns.setdefault(m.ns, []).append(m)
    assert len(by_ns["graph_footprint"]) == len(graph.edges())
    assert all(m.kind is MarkerKind.ARROW for m in by_ns["graph_footprint"])
    shafts, heads = by_ns["graph_room"], by_ns["graph_room_heads"]
    assert len(shafts) == len(heads) == len(room_edges)
    in_cycle = {v: k for k, c in enumerate(cycles) for v in c}
    for (i, j), shaft, head in zip(room_edges, shafts, heads, strict=True):
        assert shaft.kind is MarkerKind.LINE_LIST and head.kind is MarkerKind.ARROW
        a = np.array([instance.start[i].x, instance.start[i].y])
        b = np.array([instance.start[j].x, instance.start[j].y])
        pts = np.array(shaft.points)[:, :2]
        assert len(pts) >= 2 and len(pts) % 2 == 0  # dash, gap, dash ...
        # Every dash lies on the segment from i to j, and the head ends at j.
        direction = (b - a) / np.linalg.norm(b - a)
        offsets = pts - a
        np.testing.assert_allclose(offsets @ np.array([-direction[1], direction[0]]), 0, atol=1e-9)
        assert (offsets @ direction >= -1e-9).all()
        assert (offsets @ direction <= np.linalg.norm(b - a) + 1e-9).all()
        np.testing.assert_allclose(np.array(head.points[1])[:2], b, atol=1e-12)
        same_cycle = i in in_cycle and in_cycle.get(j) == in_cycle[i]
        if same_cycle:
            assert shaft.colour == CYCLE_COLOURS[in_cycle[i] % len(CYCLE_COLOURS)]
        else:
            assert shaft.colour == ROOM_EDGE_COLOUR
        assert head.colour == shaft.colour
    # Without a gripper model there are no grasp-room markers at all.
    plain = scene_markers(SceneState(instance.objects, instance.start, instance.goal))
    assert not any(m.ns.startswith("graph_room") for m in plain)


def test_a_cycle_closed_by_grasp_room_edges_is_coloured_as_one(cell):
    """Footprint swap 0 ↔ 1 plus grasp-room edges 0 → 2 → 0: one cycle of three."""
    instance, _ = small_plan(cell)
    _, cycles = dependency_edges(
        instance.objects, instance.start, instance.goal, room_edges=[(0, 2), (2, 0)]
    )
    assert cycles == [[0, 1, 2]]
    markers = scene_markers(
        SceneState(instance.objects, instance.start, instance.goal, room_edges=((0, 2), (2, 0)))
    )
    colour = CYCLE_COLOURS[0]
    assert {m.colour for m in markers if m.ns.startswith("graph_")} == {colour}
    # A grasp-room edge outside the cycle keeps its own colour.
    plain = scene_markers(
        SceneState(instance.objects, instance.start, instance.goal, room_edges=((2, 0),))
    )
    assert next(m for m in plain if m.ns == "graph_room").colour == ROOM_EDGE_COLOUR
    assert {m.colour for m in plain if m.ns == "graph_footprint"} == {colour}
    assert EDGE_COLOUR != ROOM_EDGE_COLOUR


def test_figures_draw_the_grasp_room_edges_of_every_picture_dashed(cell, room, crowded, tmp_path):
    instance = crowded
    margin = cell.tabletop.clearance
    graph, cycles = dependency_edges(
        instance.objects, instance.start, instance.goal, margin=margin, grasp_room=room
    )
    fig, ax = plt.subplots()
    try:
        drawn = _draw(ax, instance, instance.start, grasp_room=room, margin=margin)
        dashed = _dashed_arrows(ax)
    finally:
        plt.close(fig)
    assert drawn["edges"] == len(graph.edges()) and drawn["cycles"] == len(cycles)
    assert drawn["room_edges"] == len(room_only_edges(graph)) == len(dashed) > 0
    # The plan's pictures have them too (task-only moves suffice for the pictures).
    plan = {"steps": [], "cell": {"workspace": {"x": [-0.25, 0.25], "y": [-0.3, 0.3]}}}
    paths = write_plan_figures(plan, instance, tmp_path, cell=cell)
    assert [p.name for p in paths] == ["graph_start.png"]
