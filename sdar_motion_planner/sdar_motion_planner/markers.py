"""What RViz shows of a rearrangement, as plain marker descriptions (ROS-free).

One :class:`MarkerSpec` per ``visualization_msgs/Marker`` (kinds carry the message's
constants), all in the ``table`` frame: the objects where they are, with id labels; the goal
outlines; the dependency graph as arrows (footprint edges solid, grasp-room edges dashed with
an arrowhead, each kind in its own namespace; edges inside a cycle — of either kind — in that
cycle's colour); buffer poses; the planned TCP path of each arm for the current step.
:mod:`marker_conversions` turns the specs into a ``MarkerArray``; the recorder,
``sdar record-plan`` and the live marker publisher all draw through here. Colours, footprints
and the graph's edges and cycles are :mod:`scene_drawing`'s, as in the viewer and the figures.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from sdar_description.cell import Cell
from sdar_task_planner.arrangement import ObjectSpec, Pose2, Shape
from sdar_task_planner.grasp_constraints import GraspRoom

from .scene_drawing import (
    ARM_COLOURS,
    BUFFER_COLOUR,
    EDGE_COLOUR,
    RGBA,
    ROOM_EDGE_COLOUR,
    TEXT_COLOUR,
    cycle_colours,
    dependency_edges,
    edge_colour,
    footprint,
    object_colour,
    room_only_edges,
)
from .ur_kinematics import DH, forward_kinematics

FRAME = "table"

OUTLINE_Z = 0.002  # [m] goal outlines just above the table surface
EDGE_Z = 0.005  # [m] above the objects' tops
LINE_WIDTH = 0.004  # [m]
ARROW_SHAFT = 0.006  # [m]
DASH = 0.015  # [m] dash and gap length of a grasp-room edge
HEAD = 0.02  # [m] length of a grasp-room edge's arrowhead


class MarkerKind(enum.IntEnum):
    """visualization_msgs/Marker types used here (the message's constants)."""

    ARROW = 0
    CUBE = 1
    CYLINDER = 3
    LINE_STRIP = 4
    LINE_LIST = 5
    SPHERE_LIST = 7
    TEXT_VIEW_FACING = 9


@dataclass(frozen=True, slots=True)
class MarkerSpec:
    """One marker.

    ``position`` [m] and ``yaw`` [rad] place it in ``table``; ``scale`` [m] as the message
    defines it per kind; ``points`` (k, 3) [m] in the marker's frame.
    """

    ns: str
    id: int
    kind: MarkerKind
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    colour: RGBA = (1.0, 1.0, 1.0, 1.0)
    points: tuple[tuple[float, float, float], ...] = ()
    text: str = ""


@dataclass(frozen=True, slots=True)
class SceneState:
    """Everything the markers show at one moment.

    Attributes:
        objects: id → object.
        poses: id → current pose (objects on the table; a held object may be left out).
        goal: id → goal pose; empty = no goal outlines and no graph.
        held: id → pose (4, 4) in ``table`` of an object an arm holds (drawn there).
        buffers: id → buffer pose of an object sent to a buffer in this step or before.
        room_edges: grasp-room dependencies ``(i, j)`` known from elsewhere (drawn dashed,
            with those ``grasp_room`` finds).
        tcp_paths: arm → (N, 3) planned TCP positions [m] of the current step.
        margin: footprint clearance [m] of the dependency graph (SDAR-T's).
        grasp_room: the gripper model; given, the grasp-room edges of this moment are
            found as SDAR-T finds them (:func:`dependency_edges`).
        position_tol, angle_tol: [m], [rad] under which an object counts as at its goal.
    """

    objects: Mapping[int, ObjectSpec]
    poses: Mapping[int, Pose2]
    goal: Mapping[int, Pose2] = field(default_factory=dict)
    held: Mapping[int, npt.NDArray[np.float64]] = field(default_factory=dict)
    buffers: Mapping[int, Pose2] = field(default_factory=dict)
    room_edges: tuple[tuple[int, int], ...] = ()
    tcp_paths: Mapping[str, npt.NDArray[np.float64]] = field(default_factory=dict)
    margin: float = 0.005
    grasp_room: GraspRoom | None = field(default=None, compare=False, repr=False)
    position_tol: float = 1e-3
    angle_tol: float = 1e-2


def arm_tcp_path(cell: Cell, arm: str, q: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """(N, 3) TCP positions [m] in ``table`` of one arm along its joint positions ``q`` (N, 6)."""
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 6:
        raise ValueError(f"{arm} arm joint positions must have shape (N, 6), got {q.shape}")
    dh = DH(cell.dh_d, cell.dh_a, cell.dh_alpha)
    tool0 = cell.bases[arm] @ forward_kinematics(dh, q)
    return (tool0 @ np.append(cell.gripper.tcp_offset, 1.0))[:, :3]


def tcp_paths(cell: Cell, q: npt.ArrayLike) -> dict[str, npt.NDArray[np.float64]]:
    """Arm → (N, 3) TCP positions [m] in ``table`` along 12-DoF joint positions ``q`` (N, 12)."""
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 12:
        raise ValueError(f"joint positions must have shape (N, 12), got {q.shape}")
    return {
        arm: arm_tcp_path(cell, arm, q[:, 6 * k : 6 * k + 6]) for k, arm in enumerate(cell.arms)
    }


def _object_markers(state: SceneState) -> list[MarkerSpec]:
    out = []
    for oid, spec in sorted(state.objects.items()):
        colour = object_colour(oid)
        if oid in state.held:
            t = np.asarray(state.held[oid])
            position, yaw = tuple(map(float, t[:3, 3])), math.atan2(t[1, 0], t[0, 0])
        elif oid in state.poses:
            p = state.poses[oid]
            position, yaw = (p.x, p.y, 0.5 * spec.height), p.theta
        else:
            continue
        kind = MarkerKind.CYLINDER if spec.shape is Shape.CYLINDER else MarkerKind.CUBE
        scale = (spec.size[0], spec.size[1], spec.height)
        out.append(MarkerSpec("objects", oid, kind, position, yaw, scale, colour))
        top = (position[0], position[1], position[2] + 0.5 * spec.height + 0.02)
        out.append(
            MarkerSpec(
                "object_labels",
                oid,
                MarkerKind.TEXT_VIEW_FACING,
                top,
                scale=(0.0, 0.0, 0.03),
                colour=TEXT_COLOUR,
                text=str(oid),
            )
        )
    return out


def _goal_markers(state: SceneState) -> list[MarkerSpec]:
    out = []
    for oid, pose in sorted(state.goal.items()):
        spec = state.objects[oid]
        outline = footprint(spec, pose)
        points = tuple((float(x), float(y), OUTLINE_Z) for x, y in outline)
        r, g, b, _ = object_colour(oid)
        out.append(
            MarkerSpec(
                "goals",
                oid,
                MarkerKind.LINE_STRIP,
                scale=(LINE_WIDTH, 0.0, 0.0),
                colour=(r, g, b, 1.0),
                points=points,
            )
        )
        out.append(
            MarkerSpec(
                "goal_labels",
                oid,
                MarkerKind.TEXT_VIEW_FACING,
                (pose.x, pose.y, OUTLINE_Z + 0.01),
                scale=(0.0, 0.0, 0.025),
                colour=(r, g, b, 1.0),
                text=f"{oid}*",
            )
        )
    return out


def _centre(state: SceneState, oid: int) -> tuple[float, float, float] | None:
    if oid in state.held:
        return tuple(map(float, np.asarray(state.held[oid])[:3, 3]))
    if oid not in state.poses:
        return None
    p, h = state.poses[oid], state.objects[oid].height
    return (p.x, p.y, h + EDGE_Z)


def _dashes(a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]) -> list[tuple]:
    """LINE_LIST points of a dashed line from ``a`` to ``b`` (dash, gap, dash, ...)."""
    length = float(np.linalg.norm(b - a))
    if length <= 0.0:
        return []
    n = max(1, math.ceil(length / (2 * DASH)))
    out = []
    for k in range(n):
        s0, s1 = 2 * k * DASH / length, min(1.0, (2 * k + 1) * DASH / length)
        out += [tuple(map(float, a + s0 * (b - a))), tuple(map(float, a + s1 * (b - a)))]
    return out


def _graph_markers(state: SceneState) -> list[MarkerSpec]:
    graph, cycles = dependency_edges(
        state.objects,
        state.poses,
        state.goal,
        margin=state.margin,
        grasp_room=state.grasp_room,
        room_edges=state.room_edges,
        position_tol=state.position_tol,
        angle_tol=state.angle_tol,
    )
    cycle_of = cycle_colours(cycles)
    out = []
    for k, (i, j) in enumerate(graph.edges()):
        a, b = _centre(state, i), _centre(state, j)
        if a is None or b is None:
            continue
        out.append(
            MarkerSpec(
                "graph_footprint",
                k,
                MarkerKind.ARROW,
                scale=(ARROW_SHAFT, 2 * ARROW_SHAFT, 3 * ARROW_SHAFT),
                colour=edge_colour(i, j, cycle_of, EDGE_COLOUR),
                points=(a, b),
            )
        )
    # Grasp-room edges: a dashed shaft (LINE_LIST) and a short arrow as its head, one each
    # per edge, so RViz can show or hide them apart from the footprint edges.
    for k, (i, j) in enumerate(room_only_edges(graph)):
        a, b = _centre(state, i), _centre(state, j)
        if a is None or b is None:
            continue
        pa, pb = np.array(a), np.array(b)
        length = float(np.linalg.norm(pb - pa))
        if length <= 0.0:
            continue
        neck = pb - min(HEAD, 0.5 * length) * (pb - pa) / length
        colour = edge_colour(i, j, cycle_of, ROOM_EDGE_COLOUR)
        out.append(
            MarkerSpec(
                "graph_room",
                k,
                MarkerKind.LINE_LIST,
                scale=(LINE_WIDTH, 0.0, 0.0),
                colour=colour,
                points=tuple(_dashes(pa, neck)),
            )
        )
        out.append(
            MarkerSpec(
                "graph_room_heads",
                k,
                MarkerKind.ARROW,
                scale=(LINE_WIDTH, 2 * ARROW_SHAFT, HEAD),  # all head
                colour=colour,
                points=(tuple(map(float, neck)), b),
            )
        )
    return out


def _buffer_markers(state: SceneState) -> list[MarkerSpec]:
    out = []
    for oid, pose in sorted(state.buffers.items()):
        spec = state.objects[oid]
        points = tuple((float(x), float(y), OUTLINE_Z) for x, y in footprint(spec, pose))
        out.append(
            MarkerSpec(
                "buffers",
                oid,
                MarkerKind.LINE_STRIP,
                scale=(2 * LINE_WIDTH, 0.0, 0.0),
                colour=BUFFER_COLOUR,
                points=points,
            )
        )
    return out


def _path_markers(state: SceneState) -> list[MarkerSpec]:
    out = []
    for k, (arm, points) in enumerate(sorted(state.tcp_paths.items())):
        path = np.asarray(points, dtype=float)
        if len(path) < 2:
            continue
        out.append(
            MarkerSpec(
                "tcp_paths",
                k,
                MarkerKind.LINE_STRIP,
                scale=(LINE_WIDTH, 0.0, 0.0),
                colour=ARM_COLOURS.get(arm, TEXT_COLOUR),
                points=tuple(map(tuple, path.tolist())),
            )
        )
    return out


def scene_markers(state: SceneState) -> list[MarkerSpec]:
    """Every marker of one moment.

    Namespaces: ``objects``, ``object_labels``, ``goals``, ``goal_labels``,
    ``graph_footprint`` (arrows), ``graph_room`` (dashed shafts) and ``graph_room_heads``
    (their arrowheads), ``buffers``, ``tcp_paths``.
    """
    out = _object_markers(state)
    if state.goal:
        out += _goal_markers(state)
        out += _graph_markers(state)
    out += _buffer_markers(state)
    out += _path_markers(state)
    return out


def namespaces(markers: Iterable[MarkerSpec]) -> dict[str, int]:
    """Namespace → number of markers (for summaries and tests)."""
    counts: dict[str, int] = {}
    for m in markers:
        counts[m.ns] = counts.get(m.ns, 0) + 1
    return counts
