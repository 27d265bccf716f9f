"""What every view of a scene draws alike (ROS-free): colours, footprints, the dependency graph.

The RViz markers (:mod:`markers`), the browser viewer (:mod:`viewer`) and the step figures
(:mod:`figures`) colour each object, outline footprints, and draw the dependency graph of a
moment — footprint and grasp-room edges, edges inside a cycle in that cycle's colour — from
here, so the three agree.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np
import numpy.typing as npt
from sdar_task_planner.arrangement import ObjectSpec, Pose2, Shape
from sdar_task_planner.dependency_graph import (
    DependencyGraph,
    build_dependency_graph,
    strongly_connected_components,
)
from sdar_task_planner.grasp_constraints import GraspRoom, analyse
from sdar_task_planner.sdar_t import with_grasp_room

RGBA = tuple[float, float, float, float]

# Per-object colours (tab10), cycle colours, and fixed colours of the other layers.
PALETTE: tuple[RGBA, ...] = tuple(
    (r / 255, g / 255, b / 255, 1.0)
    for r, g, b in (
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    )
)
CYCLE_COLOURS: tuple[RGBA, ...] = (
    (0.9, 0.1, 0.1, 1.0),
    (0.9, 0.0, 0.8, 1.0),
    (1.0, 0.55, 0.0, 1.0),
    (0.6, 0.0, 0.9, 1.0),
)
EDGE_COLOUR: RGBA = (0.2, 0.2, 0.2, 1.0)
ROOM_EDGE_COLOUR: RGBA = (0.25, 0.45, 0.6, 1.0)  # grasp-room edges outside cycles
BUFFER_COLOUR: RGBA = (1.0, 0.85, 0.0, 0.8)
ARM_COLOURS: Mapping[str, RGBA] = {"left": (0.1, 0.4, 1.0, 1.0), "right": (1.0, 0.45, 0.0, 1.0)}
TEXT_COLOUR: RGBA = (1.0, 1.0, 1.0, 1.0)
CYLINDER_SIDES = 32  # sides of a cylinder's footprint outline


def object_colour(object_id: int) -> RGBA:
    """The colour of an object everywhere (markers, viewer, figures)."""
    return PALETTE[object_id % len(PALETTE)]


def footprint(spec: ObjectSpec, pose: Pose2) -> npt.NDArray[np.float64]:
    """(k, 2) closed outline of an object's footprint at a pose [m] in ``table``."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    if spec.shape is Shape.CYLINDER:
        a = np.linspace(0.0, 2.0 * math.pi, CYLINDER_SIDES + 1)
        local = 0.5 * spec.size[0] * np.stack([np.cos(a), np.sin(a)], axis=1)
    else:
        hx, hy = 0.5 * spec.size[0], 0.5 * spec.size[1]
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy], [hx, hy]])
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([pose.x, pose.y])


def dependency_edges(
    objects: Mapping[int, ObjectSpec],
    poses: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    *,
    margin: float = 0.005,
    grasp_room: GraspRoom | None = None,
    room_edges: Iterable[tuple[int, int]] = (),
    position_tol: float = 1e-3,
    angle_tol: float = 1e-2,
) -> tuple[DependencyGraph, list[list[int]]]:
    """The dependency graph of ``poses → goal`` and its cycles (SCCs of ≥ 2).

    Footprint edges always; with ``grasp_room`` also the grasp-room edges and the objects
    that must make room, as SDAR-T finds them for this arrangement
    (``graph.grasp_edges()``, ``graph.make_room``). ``room_edges`` are grasp-room edges known
    from elsewhere (a plan's record); they join the graph's. Cycles run over both kinds of
    edge, as the planner's do. Objects left out of ``poses`` are held (they block nothing).
    """
    on_table = {i: p for i, p in poses.items() if i in goal}
    off_table = [i for i in goal if i not in on_table]
    current = dict(on_table)
    for i in off_table:  # held: placeholder pose, blocks nothing (off_table)
        current[i] = Pose2(1e3 + i, 1e3, 0.0)
    graph = build_dependency_graph(
        objects,
        current,
        goal,
        margin=margin,
        position_tol=position_tol,
        angle_tol=angle_tol,
        off_table=off_table,
    )
    if grasp_room is not None:
        analysis = analyse(grasp_room, objects, current, goal, done=graph.done, held=off_table)
        graph = with_grasp_room(graph, analysis)
    extra = [(i, j) for i, j in room_edges if i != j and i in goal and j in goal]
    if extra:
        grasp = {v: set(ws) for v, ws in graph.grasp_successors.items()}
        for i, j in extra:
            grasp.setdefault(i, set()).add(j)
        graph = DependencyGraph(
            nodes=graph.nodes,
            successors=graph.successors,
            done=graph.done,
            grasp_successors={v: frozenset(ws) for v, ws in grasp.items()},
            make_room=graph.make_room,
        )
    every = {v: set(graph.successors.get(v, ())) for v in graph.nodes}
    for i, j in graph.grasp_edges():
        every.setdefault(i, set()).add(j)
    nodes = set(every) | {j for ws in every.values() for j in ws}
    cycles = [c for c in strongly_connected_components(nodes, every) if len(c) > 1]
    return graph, cycles


def room_only_edges(graph: DependencyGraph) -> list[tuple[int, int]]:
    """The grasp-room edges that are not footprint edges too (a footprint edge is drawn once)."""
    return [(i, j) for i, j in graph.grasp_edges() if j not in graph.successors.get(i, ())]


def cycle_colours(cycles: Iterable[Iterable[int]]) -> dict[int, tuple[int, RGBA]]:
    """Object id → (index of its cycle, that cycle's colour)."""
    colours = CYCLE_COLOURS
    return {v: (k, colours[k % len(colours)]) for k, cycle in enumerate(cycles) for v in cycle}


def edge_colour(i: int, j: int, cycle_of: Mapping[int, tuple[int, RGBA]], default: RGBA) -> RGBA:
    """The colour of edge ``i → j``: its cycle's when both ends lie in the same cycle."""
    a, b = cycle_of.get(i), cycle_of.get(j)
    return a[1] if a is not None and b is not None and a[0] == b[0] else default
