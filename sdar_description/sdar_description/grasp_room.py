"""Grasp room: the grasp set of an object and whether the 2F-85 fits beside its neighbours.

One grasp-set definition for the task planner (SDAR-T's grasp-room dependencies), the
motion planner (:func:`sdar_motion_planner.grasps.sample_grasps`), the generators and
the checker:

- box: closing across either side that fits the gripper (``max_grasp_width``), each
  also turned by π (the wrist reaches the two differently);
- cylinder: ``CYLINDER_DIRECTIONS`` closing directions, evenly spaced.

A *top-down* grasp (approach angle 0) of an object puts the pinch point (midway between
the pad centres at the object's width) on the object's vertical axis at
:func:`grasp_height`, the tool's z axis pointing down and its y axis (the closing axis)
along the closing direction. The room test places every fitted gripper primitive
(``cell.collision`` of the 2F-85 links, via :func:`sdar_description.gripper.link_poses`,
plus ``wrist_3_link``, which is rigid in tool0) there, at the pre-grasp opening and
closed on the object (:func:`grasp_openings`), and asks Coal whether any touches a
neighbour's full box/cylinder.
``wrist_2_link`` is left out: its pose depends on the last wrist joint, i.e. on IK.

ROS-free and independent of the task planner's types: shapes are ``"box"`` or
``"cylinder"`` with sizes ``(x, y, z)`` / ``(diameter, diameter, height)`` [m]; poses
are ``(x, y, theta)`` in the `table` frame [m, rad].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import coal
import numpy as np
import numpy.typing as npt
from scipy.interpolate import CubicSpline

from .cell import Cell, rpy_matrix, transform
from .gripper import link_poses, opening_at, pinch_point

CYLINDER_DIRECTIONS = 8
# [m] The clearance a grasp needs to count as free: the motion planner's collision margin
# (sdar_motion_planner's MotionOptions.collision_margin), so that a grasp the task planner
# and the generators call free is one SDAR-M can plan (they livelocked on the 0–3 mm
# between the two otherwise).
GRASP_CLEARANCE = 0.003
"""Closing directions of a cylinder (every 45°)."""

_TIP_LINKS = ("robotiq_85_left_finger_tip_link", "robotiq_85_right_finger_tip_link")
# wrist_3_link -> flange -> tool0 (ur_description): rigid, so wrist_3 rides on tool0.
_TOOL0_IN_WRIST3 = transform((0, 0, 0), (0, -math.pi / 2, -math.pi / 2)) @ transform(
    (0, 0, 0), (math.pi / 2, 0, math.pi / 2)
)
_WRIST3_IN_TOOL0 = np.linalg.inv(_TOOL0_IN_WRIST3)


@dataclass(frozen=True, slots=True)
class GraspDirection:
    """One closing direction of a grasp set.

    Attributes:
        closing_angle: direction of the closing axis in the object frame [rad].
        width: object width across the fingers [m].
    """

    closing_angle: float
    width: float


def grasp_directions(
    shape: str,
    size: Sequence[float],
    *,
    max_width: float,
    cylinder_directions: int = CYLINDER_DIRECTIONS,
) -> tuple[GraspDirection, ...]:
    """The grasp set of an object (see the module docstring), in a fixed order.

    Args:
        shape: ``"box"`` or ``"cylinder"``.
        size: (3,) extents [m]; a cylinder's is (diameter, diameter, height).
        max_width: widest object the gripper closes on [m].
        cylinder_directions: closing directions of a cylinder.
    """
    if shape == "cylinder":
        return tuple(
            GraspDirection(2 * math.pi * k / cylinder_directions, float(size[0]))
            for k in range(cylinder_directions)
        )
    if shape != "box":
        raise ValueError(f"shape must be 'box' or 'cylinder', got {shape!r}")
    out: list[GraspDirection] = []
    for closing, width in ((0.0, float(size[0])), (0.5 * math.pi, float(size[1]))):
        if width <= max_width:
            out += [GraspDirection(closing, width), GraspDirection(closing + math.pi, width)]
    return tuple(out)


@dataclass(frozen=True, slots=True)
class FingerExtent:
    """Where one finger tip's modelled shape lies around the pinch point, in tool0 axes [m].

    ``inner``/``outer``: nearest and farthest distance from the closing centre line along
    the closing axis (tool y); ``half_width``: half extent along tool x; ``below``: how far
    the tip reaches past the pinch point along tool z (towards the table in a top-down
    grasp); ``pinch_z``: the pinch point's tool0 z.
    """

    inner: float
    outer: float
    half_width: float
    below: float
    pinch_z: float


def _primitive_points(prim: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], float]:
    """Points (k, 3) whose convex hull dilated by the returned radius is the primitive."""
    if len(prim) == 7:
        return np.array([prim[:3], prim[3:6]]), float(prim[6])
    half = 0.5 * np.asarray(prim[6:9])
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    return corners @ rpy_matrix(prim[3:6]).T + prim[:3], 0.0


_KNUCKLE_TABLES: dict[int, CubicSpline] = {}


def _knuckle(cell: Cell, opening: float) -> float:
    """The knuckle angle [rad] at ``opening`` [m], clamped to the gripper's range.

    A cubic spline through 129 exact (opening, knuckle) samples, per cell: a fresh
    :func:`~sdar_description.gripper.knuckle_at` per object width (a root search over
    the linkage) made the first grasp-room query of a table cost a second.
    """
    g = cell.gripper
    spline = _KNUCKLE_TABLES.get(id(cell))
    if spline is None:
        knuckles = np.linspace(0.0, g.knuckle_max, 129)
        openings = np.array([opening_at(g.raw, k) for k in knuckles])
        spline = CubicSpline(openings[::-1], knuckles[::-1])
        _KNUCKLE_TABLES[id(cell)] = spline
    lo, hi = float(spline.x[0]), float(spline.x[-1])
    return float(np.clip(spline(min(max(float(opening), lo), hi)), 0.0, g.knuckle_max))


_EXTENT_CACHE: dict[tuple[int, float], FingerExtent] = {}


def finger_extent(cell: Cell, opening: float) -> FingerExtent:
    """The finger tips' modelled extent (their collision primitives) at ``opening`` [m]."""
    key = (id(cell), round(float(opening), 6))
    hit = _EXTENT_CACHE.get(key)
    if hit is not None:
        return hit
    knuckle = _knuckle(cell, key[1])
    poses = link_poses(cell.gripper.raw, knuckle)
    pinch = pinch_point(cell.gripper.raw, knuckle)
    inner, outer, half_width, below = np.inf, 0.0, 0.0, -np.inf
    for link in _TIP_LINKS:
        for prim in cell.collision.get(link, ()):
            pts, r = _primitive_points(np.asarray(prim, dtype=float))
            pts = pts @ poses[link][:3, :3].T + poses[link][:3, 3] - pinch
            inner = min(inner, float(np.min(np.abs(pts[:, 1]))) - r)
            outer = max(outer, float(np.max(np.abs(pts[:, 1]))) + r)
            half_width = max(half_width, float(np.max(np.abs(pts[:, 0]))) + r)
            below = max(below, float(np.max(pts[:, 2])) + r)
    out = FingerExtent(max(inner, 0.0), outer, half_width, below, float(pinch[2]))
    _EXTENT_CACHE[key] = out
    return out


def grasp_height(cell: Cell, height: float, width: float) -> float:
    """Height of the pinch point above the table at a grasp [m].

    ``grasp_depth`` below the object's top (``height`` [m]), but never so low that the
    finger tips (closed on ``width`` [m]) come within ``grasp_depth / 4`` of the table,
    and at least at a quarter of the object's height.
    """
    tip_room = finger_extent(cell, width).below + 0.25 * cell.grasp_depth
    return max(height - cell.grasp_depth, tip_room, 0.25 * height)


def pregrasp_opening(cell: Cell, width: float) -> float:
    """The opening [m] the fingers approach an object of ``width`` [m] with."""
    g = cell.gripper
    return min(g.max_opening, width + 2 * g.finger_clearance)


def tool0_at_grasp(
    cell: Cell, pose: Sequence[float], height: float, direction: GraspDirection
) -> npt.NDArray[np.float64]:
    """tool0 pose (4, 4) in the `table` frame for a top-down grasp of an object.

    The TCP lies on the object's vertical axis, the pinch point at :func:`grasp_height`
    (the convention of ``sdar_motion_planner.grasps.sample_grasps``).

    Args:
        pose: the object's (x, y, theta) [m, rad].
        height: the object's height [m].
        direction: the grasp's closing direction and width.
    """
    yaw = float(pose[2]) + direction.closing_angle
    c, s = math.cos(yaw), math.sin(yaw)
    # Tool axes in the table frame: x = y × z, y = closing axis, z = down.
    t = np.array([[-s, c, 0.0, 0.0], [c, s, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0, 0, 0, 1.0]])
    off = cell.gripper.tcp_offset
    # TCP pinch_z - tcp_z above the pinch point; tool0 tcp_offset behind the TCP.
    tcp_z = grasp_height(cell, height, direction.width) + (
        finger_extent(cell, direction.width).pinch_z - float(off[2])
    )
    t[0, 3] = float(pose[0]) - (-s * off[0] + c * off[1])
    t[1, 3] = float(pose[1]) - (c * off[0] + s * off[1])
    t[2, 3] = tcp_z + float(off[2])
    return t


@dataclass(frozen=True)
class GripperShape:
    """The 2F-85 (and wrist_3) as Coal primitives in tool0, at one opening.

    Attributes:
        geometries: Coal shapes.
        placements: each shape's pose in tool0, as Coal transforms.
        centres: (k, 3) centre of a ball around each shape, tool0 [m].
        radii: (k,) that ball's radius [m].
        reach_xy: radius [m] around the tool0 z axis that contains every shape.
        depth: farthest [m] any shape reaches along tool0 +z (down in a top-down grasp).
    """

    geometries: tuple[coal.CollisionGeometry, ...]
    placements: tuple[coal.Transform3s, ...]
    centres: npt.NDArray[np.float64]
    radii: npt.NDArray[np.float64]
    reach_xy: float
    depth: float


_SHAPE_CACHE: dict[tuple[int, float, bool], GripperShape] = {}


def _coal_primitive(
    prim: npt.NDArray[np.float64],
) -> tuple[coal.CollisionGeometry, npt.NDArray[np.float64]]:
    """A fitted primitive as a Coal shape and its pose (4, 4) in its link frame."""
    if len(prim) == 7:
        a, b, r = prim[:3], prim[3:6], float(prim[6])
        axis = b - a
        length = float(np.linalg.norm(axis))
        t = np.eye(4)
        t[:3, 3] = 0.5 * (a + b)
        if length > 1e-12:
            z = axis / length
            x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
            x /= np.linalg.norm(x)
            t[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
        return coal.Capsule(r, length), t
    if len(prim) == 9:
        return coal.Box(*(float(v) for v in prim[6:9])), transform(prim[:3], prim[3:6])
    raise ValueError(f"collision primitive must have 7 (capsule) or 9 (box) numbers, got {prim!r}")


def gripper_shape(cell: Cell, opening: float, *, wrist: bool = True) -> GripperShape:
    """The gripper's fitted primitives at ``opening`` [m] in tool0 (cached per cell)."""
    key = (id(cell), round(float(opening), 6), wrist)
    hit = _SHAPE_CACHE.get(key)
    if hit is not None:
        return hit
    poses = link_poses(cell.gripper.raw, _knuckle(cell, key[1]))
    if wrist:
        poses = {**poses, "wrist_3_link": _WRIST3_IN_TOOL0}
    geoms, placements, centres, radii = [], [], [], []
    reach = depth = 0.0
    for link, pose in poses.items():
        for row in cell.collision.get(link, ()):
            prim = np.asarray(row, dtype=float)
            geom, local = _coal_primitive(prim)
            geoms.append(geom)
            placements.append(_coal_tf(pose @ local))
            pts, r = _primitive_points(prim)
            pts = pts @ pose[:3, :3].T + pose[:3, 3]
            centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
            centres.append(centre)
            radii.append(float(np.max(np.linalg.norm(pts - centre, axis=1))) + r)
            reach = max(reach, float(np.max(np.hypot(pts[:, 0], pts[:, 1]))) + r)
            depth = max(depth, float(np.max(pts[:, 2])) + r)
    out = GripperShape(
        tuple(geoms), tuple(placements), np.array(centres), np.array(radii), reach, depth
    )
    _SHAPE_CACHE[key] = out
    return out


def _solid(shape: str, size: Sequence[float]) -> coal.CollisionGeometry:
    if shape == "cylinder":
        return coal.Cylinder(0.5 * float(size[0]), float(size[2]))
    return coal.Box(float(size[0]), float(size[1]), float(size[2]))


_SOLID_CACHE: dict[tuple[str, tuple[float, ...]], coal.CollisionGeometry] = {}


def grasp_openings(cell: Cell, width: float) -> tuple[float, float]:
    """The finger openings [m] of a grasp of ``width`` [m]: pre-grasp, and closed on it.

    The fingers approach and release at :func:`pregrasp_opening` and hold the object
    closed on ``width``; the 2F-85's linkage takes other space at each (its inner
    knuckles swing down and out as the pads close), so a grasp has room only where both
    are clear. The motion layer checks the same two openings (open at pick and place,
    closed while the object is held).
    """
    return pregrasp_opening(cell, width), min(float(width), cell.gripper.max_opening)


def gripper_hits(
    cell: Cell,
    *,
    size: Sequence[float],
    pose: Sequence[float],
    direction: GraspDirection,
    other_shape: str,
    other_size: Sequence[float],
    other_pose: Sequence[float],
    wrist: bool = True,
    clearance: float = 0.0,
) -> bool:
    """Whether the 2F-85 at a top-down grasp of one object touches another.

    Args:
        size, pose: the grasped object ((3,) [m], (x, y, theta) [m, rad]).
        direction: the grasp (closing direction, width); the fingers are tested at both
            :func:`grasp_openings` (open to approach and release, closed on the object).
        other_shape, other_size, other_pose: the neighbour (``"box"``/``"cylinder"``),
            a full-height solid standing on the table.
        wrist: include ``wrist_3_link``.
        clearance: [m] closer than this counts as touching.
    """
    frame = _grasp_frame(cell, float(size[2]), direction.width, wrist)
    # tool0 as :func:`tool0_at_grasp` builds it (the same arithmetic, so the same bits),
    # without the matrix: most neighbours are rejected by the two bounds below.
    yaw = float(pose[2]) + direction.closing_angle
    c, s = math.cos(yaw), math.sin(yaw)
    tx = float(pose[0]) - (-s * frame.off_x + c * frame.off_y)
    ty = float(pose[1]) - (c * frame.off_x + s * frame.off_y)
    if other_shape == "cylinder":
        other_r = 0.5 * float(other_size[0])
    else:
        other_r = 0.5 * math.hypot(float(other_size[0]), float(other_size[1]))
    h = float(other_size[2])
    # The neighbour in tool0 (x = y × z, y = closing axis, z = down): its axis at
    # (rx, ry), spanning tool z [z0 - h, z0].
    dx, dy = float(other_pose[0]) - tx, float(other_pose[1]) - ty
    rx = -s * dx + c * dy
    ry = c * dx + s * dy
    z0 = frame.z0
    solid_tf = None
    for grip in frame.shapes:
        if (
            math.hypot(rx, ry) > grip.reach_xy + other_r + clearance
            or z0 - grip.depth > h + clearance
        ):
            continue
        centres, r = grip.centres, grip.radii + clearance
        near = (np.hypot(centres[:, 0] - rx, centres[:, 1] - ry) <= r + other_r) & (
            centres[:, 2] + r >= z0 - h
        )
        if not near.any():
            continue
        key = (other_shape, tuple(round(float(v), 9) for v in other_size))
        solid = _SOLID_CACHE.get(key)
        if solid is None:
            solid = _SOLID_CACHE.setdefault(key, _solid(other_shape, other_size))
        if solid_tf is None:
            # Neighbour's pose in tool0: tool0^T (R_z(theta), centre at half height).
            tool0 = np.array([[-s, c, 0.0], [c, s, 0.0], [0.0, 0.0, -1.0]])
            rel = np.eye(4)
            ct, st = math.cos(float(other_pose[2])), math.sin(float(other_pose[2]))
            world = np.array([[ct, -st, 0.0], [st, ct, 0.0], [0.0, 0.0, 1.0]])
            rel[:3, :3] = tool0.T @ world
            rel[:3, 3] = [rx, ry, z0 - 0.5 * h]
            solid_tf = _coal_tf(rel)
        req, res = coal.CollisionRequest(), coal.CollisionResult()
        req.security_margin = clearance
        for k in np.flatnonzero(near):
            res.clear()
            if coal.collide(grip.geometries[k], grip.placements[k], solid, solid_tf, req, res):
                return True
    return False


@dataclass(frozen=True, slots=True)
class _GraspFrame:
    """What :func:`gripper_hits` needs of a grasp beyond its pose (cached per cell).

    Attributes:
        off_x, off_y: tool0's TCP offset in its x, y [m].
        z0: tool0's height above the table [m] (:func:`tool0_at_grasp`).
        shapes: the gripper at both :func:`grasp_openings`.
    """

    off_x: float
    off_y: float
    z0: float
    shapes: tuple[GripperShape, ...]


_FRAME_CACHE: dict[tuple[int, float, float, bool], _GraspFrame] = {}


def _grasp_frame(cell: Cell, height: float, width: float, wrist: bool) -> _GraspFrame:
    key = (id(cell), height, width, wrist)
    hit = _FRAME_CACHE.get(key)
    if hit is None:
        tool0 = tool0_at_grasp(cell, (0.0, 0.0, 0.0), height, GraspDirection(0.0, width))
        off = cell.gripper.tcp_offset
        shapes = tuple(gripper_shape(cell, o, wrist=wrist) for o in grasp_openings(cell, width))
        hit = _FRAME_CACHE[key] = _GraspFrame(
            float(off[0]), float(off[1]), float(tool0[2, 3]), shapes
        )
    return hit


def _coal_tf(t: npt.NDArray[np.float64]) -> coal.Transform3s:
    return coal.Transform3s(np.ascontiguousarray(t[:3, :3]), np.ascontiguousarray(t[:3, 3]))
