"""Grasp sampling (paper §IV-B.1, Fig. 3): top-down grasps first, then tilted ones.

A grasp is fixed in the object frame (origin at the object's centre, z up), so
the same grasp gives the TCP at the pick pose and at the place pose. The fingers
close along the grasp's closing axis (tool y); the approach angle tilts the tool
about that axis away from vertical.

The 2F-85's pads move along an arc as they close, so the pinch point (midway
between the pad centres) lies at a different depth for every object width; a
grasp puts the pinch point, at the object's width, at the grasp height, and the
TCP where the tool frame then is. Finger room comes from the fitted finger-tip
primitives at the opening in question (:func:`finger_extent`). The grasp set, the
finger extent and the grasp height are shared with the task planner
(:mod:`sdar_description.grasp_room`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from sdar_description.cell import Cell
from sdar_description.grasp_room import (
    CYLINDER_DIRECTIONS,
    FingerExtent,
    finger_extent,
    grasp_directions,
    pregrasp_opening,
)
from sdar_description.grasp_room import grasp_height as room_grasp_height
from sdar_task_planner.arrangement import ObjectSpec, Pose2
from sdar_task_planner.grasp_constraints import GraspRoom

from .collision import object_transform

__all__ = [
    "FingerExtent",
    "Grasp",
    "blocked_directions",
    "direction_bit",
    "finger_extent",
    "fingers_clear",
    "grasp_height",
    "sample_grasps",
]


@dataclass(frozen=True)
class Grasp:
    """A two-finger grasp of one object.

    Attributes:
        approach_angle: tilt of the tool from vertical [rad] (0 = top-down).
        closing_angle: direction of the closing axis in the object frame [rad].
        opening: finger opening before closing [m].
        width: object width across the fingers [m] (the opening when closed).
        object_T_tcp: TCP pose (4, 4) in the object frame.
    """

    approach_angle: float
    closing_angle: float
    opening: float
    width: float
    object_T_tcp: npt.NDArray[np.float64]

    def tcp_at(self, spec: ObjectSpec, pose: Pose2) -> npt.NDArray[np.float64]:
        """TCP pose (4, 4) in the `table` frame when the object lies at ``pose``."""
        return object_transform(spec, pose) @ self.object_T_tcp

    def yaw_at(self, pose: Pose2) -> float:
        """Closing-axis direction about table +z [rad] for the object at ``pose``."""
        return pose.theta + self.closing_angle

    def describe(self, pose: Pose2) -> dict[str, float]:
        """The ``grasp`` block of a plan-file move."""
        return {
            "approach_angle": round(self.approach_angle, 6),
            "yaw": round(self.yaw_at(pose), 6),
            "opening": round(self.opening, 6),
        }


def grasp_height(cell: Cell, spec: ObjectSpec, width: float | None = None) -> float:
    """Height of the pinch point above the table at the grasp [m].

    ``grasp_depth`` below the object's top, but never so low that the finger tips
    (closed on ``width``) come within ``grasp_depth / 4`` of the table, and at least at
    a quarter of the object's height (:func:`sdar_description.grasp_room.grasp_height`).
    """
    return room_grasp_height(cell, spec.height, spec.size[0] if width is None else width)


def _tcp_in_object(
    closing: float, tilt: float, z: float, pinch_below_tcp: float = 0.0
) -> npt.NDArray[np.float64]:
    c, s = math.cos(closing), math.sin(closing)
    y_axis = np.array([c, s, 0.0])
    z_down = np.array([0.0, 0.0, -1.0])
    x_axis = np.cross(y_axis, z_down)
    rot = np.stack([x_axis, y_axis, z_down], axis=1)
    # Tilt about the closing axis (tool y).
    ct, st = math.cos(tilt), math.sin(tilt)
    tilt_y = np.array([[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]])
    t = np.eye(4)
    t[:3, :3] = rot @ tilt_y
    # The pinch point lies pinch_below_tcp along tool z from the TCP.
    t[:3, 3] = np.array([0.0, 0.0, z]) - pinch_below_tcp * t[:3, 2]
    return t


def sample_grasps(
    cell: Cell,
    spec: ObjectSpec,
    *,
    approach_angles: tuple[float, ...] = (0.0, 0.3, 0.6),
    cylinder_yaws: int = CYLINDER_DIRECTIONS,
) -> list[Grasp]:
    """Grasps of an object, top-down first, then by increasing approach angle.

    The closing directions are the shared grasp set
    (:func:`sdar_description.grasp_room.grasp_directions`): box, either side that fits
    the gripper, each also turned by π; cylinder, ``cylinder_yaws`` directions. Each is
    repeated for every angle of ``approach_angles``.
    """
    g = cell.gripper
    sides = [
        (d.closing_angle, d.width)
        for d in grasp_directions(
            spec.shape.value,
            spec.size,
            max_width=cell.tabletop.max_grasp_width,
            cylinder_directions=cylinder_yaws,
        )
    ]
    out = []
    tcp_z = float(g.tcp_offset[2])
    for tilt in approach_angles:
        for closing, width in sides:
            opening = pregrasp_opening(cell, width)
            z_local = grasp_height(cell, spec, width) - 0.5 * spec.height
            shift = finger_extent(cell, width).pinch_z - tcp_z
            out.append(
                Grasp(tilt, closing, opening, width, _tcp_in_object(closing, tilt, z_local, shift))
            )
    return out


def fingers_clear(
    cell: Cell,
    grasp: Grasp,
    spec: ObjectSpec,
    pose: Pose2,
    *,
    objects: Mapping[int, ObjectSpec],
    neighbours: Mapping[int, Pose2],
) -> bool:
    """True when no neighbour blocks the grasp's closing direction (the grasp-room model).

    The task planner's model (:class:`~sdar_task_planner.grasp_constraints.GraspRoom`:
    the 2F-85 and wrist 3, top-down, open to the pre-grasp opening and closed on the
    object, against each neighbour's solid, in Coal), so that SDAR-M and SDAR-T agree
    on which grasps have room. A quick filter before the exact 3-D check of the whole
    arm; a 2-D footprint test that ignored heights refused grasps above shorter
    neighbours that SDAR-T counted on, and the two layers livelocked.
    """
    room = grasp_room(cell)
    index = _direction_index(room, spec, grasp)
    for oid, other in neighbours.items():
        if room.blocked(spec, pose, objects[oid], other) >> index & 1:
            return False
    return True


def blocked_directions(
    cell: Cell,
    spec: ObjectSpec,
    pose: Pose2,
    *,
    objects: Mapping[int, ObjectSpec],
    neighbours: Mapping[int, Pose2],
    wanted: int = -1,
) -> int:
    """The closing directions some neighbour blocks at ``pose``: a :func:`direction_bit` mask.

    The model of :func:`fingers_clear`, with the same answer for each grasp, asking each
    neighbour once. ``wanted``: the directions the caller asks about; it stops once all
    of them are blocked.
    """
    room = grasp_room(cell)
    mask = 0
    for oid, other in neighbours.items():
        mask |= room.blocked(spec, pose, objects[oid], other)
        if mask & wanted == wanted:
            break
    return mask


def direction_bit(cell: Cell, spec: ObjectSpec, grasp: Grasp) -> int:
    """The bit of the grasp's closing direction in :func:`blocked_directions` masks."""
    return 1 << _direction_index(grasp_room(cell), spec, grasp)


_ROOMS: dict[int, GraspRoom] = {}


def grasp_room(cell: Cell) -> GraspRoom:
    """One cached grasp-room model per cell object."""
    room = _ROOMS.get(id(cell))
    if room is None or room.cell is not cell:
        room = _ROOMS[id(cell)] = GraspRoom(cell)
    return room


def _direction_index(room: GraspRoom, spec: ObjectSpec, grasp: Grasp) -> int:
    """The grasp's closing direction in the shared grasp set (sample_grasps draws from it)."""
    for k, d in enumerate(room.grasps(spec)):
        turn = (d.closing_angle - grasp.closing_angle) % (2 * math.pi)
        if min(turn, 2 * math.pi - turn) < 1e-9 and abs(d.width - grasp.width) < 1e-9:
            return k
    raise ValueError(f"grasp closing at {grasp.closing_angle:.6f} rad is not in the grasp set")
