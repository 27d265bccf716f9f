"""Exact footprint geometry: oriented rectangles and discs in the table plane.

Two footprints *conflict* when the Euclidean distance between them is below a
clearance margin (``margin = 0``: when their interiors intersect). The tests
compare these functions with a brute-force point-sampling reference.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from .arrangement import ObjectSpec, Pose2, Shape


def rectangle_corners(spec: ObjectSpec, pose: Pose2) -> npt.NDArray[np.float64]:
    """Corners (4, 2) [m] of a box footprint, counter-clockwise, `table` frame."""
    hx, hy = 0.5 * spec.size[0], 0.5 * spec.size[1]
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([pose.x, pose.y])


def _corners_tuple(spec: ObjectSpec, pose: Pose2) -> list[tuple[float, float]]:
    hx, hy = 0.5 * spec.size[0], 0.5 * spec.size[1]
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    return [
        (pose.x + c * lx - s * ly, pose.y + s * lx + c * ly)
        for lx, ly in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))
    ]


def _point_segment_distance(
    px: float, py: float, ax: float, ay: float, bx: float, by: float
) -> float:
    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0.0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / length2))
    return math.hypot(px - (ax + t * dx), py - (ay + t * dy))


def _polygon_gap(p: list[tuple[float, float]], q: list[tuple[float, float]]) -> float:
    """Largest separation of two convex polygons along their edge normals (SAT).

    Negative when they overlap (the value is then minus the smallest penetration
    along those axes); a lower bound of their Euclidean distance otherwise.
    """
    best = -math.inf
    for poly in (p, q):
        for k in range(len(poly)):
            ax, ay = poly[k]
            bx, by = poly[(k + 1) % len(poly)]
            nx, ny = by - ay, ax - bx
            norm = math.hypot(nx, ny)
            nx, ny = nx / norm, ny / norm
            pmin, pmax = _extent(p, nx, ny)
            qmin, qmax = _extent(q, nx, ny)
            best = max(best, qmin - pmax, pmin - qmax)
    return best


def _extent(poly: list[tuple[float, float]], nx: float, ny: float) -> tuple[float, float]:
    """Smallest and largest projection of the polygon's corners on (nx, ny)."""
    lo = hi = poly[0][0] * nx + poly[0][1] * ny
    for x, y in poly[1:]:
        v = x * nx + y * ny
        if v < lo:
            lo = v
        elif v > hi:
            hi = v
    return lo, hi


def _polygon_distance(p: list[tuple[float, float]], q: list[tuple[float, float]]) -> float:
    gap = _polygon_gap(p, q)
    if gap <= 0.0:
        return 0.0
    best = math.inf
    for a, b in ((p, q), (q, p)):
        for px, py in a:
            for k in range(len(b)):
                ax, ay = b[k]
                bx, by = b[(k + 1) % len(b)]
                best = min(best, _point_segment_distance(px, py, ax, ay, bx, by))
    return best


def _point_polygon_distance(px: float, py: float, poly: list[tuple[float, float]]) -> float:
    """Distance from a point to a convex counter-clockwise polygon (0 inside)."""
    inside = True
    for k in range(len(poly)):
        ax, ay = poly[k]
        bx, by = poly[(k + 1) % len(poly)]
        if (bx - ax) * (py - ay) - (by - ay) * (px - ax) < 0.0:
            inside = False
            break
    if inside:
        return 0.0
    return min(
        _point_segment_distance(px, py, *poly[k], *poly[(k + 1) % len(poly)])
        for k in range(len(poly))
    )


def footprint_distance(a: ObjectSpec, pa: Pose2, b: ObjectSpec, pb: Pose2) -> float:
    """Euclidean distance [m] between two footprints; 0 when they intersect."""
    if a.shape is Shape.CYLINDER and b.shape is Shape.CYLINDER:
        d = math.hypot(pa.x - pb.x, pa.y - pb.y) - 0.5 * a.size[0] - 0.5 * b.size[0]
        return max(0.0, d)
    if a.shape is Shape.CYLINDER:
        a, pa, b, pb = b, pb, a, pa
    if b.shape is Shape.CYLINDER:
        d = _point_polygon_distance(pb.x, pb.y, _corners_tuple(a, pa)) - 0.5 * b.size[0]
        return max(0.0, d)
    return _polygon_distance(_corners_tuple(a, pa), _corners_tuple(b, pb))


def footprints_conflict(
    a: ObjectSpec, pa: Pose2, b: ObjectSpec, pb: Pose2, *, margin: float = 0.0
) -> bool:
    """True when two footprints intersect or lie closer than ``margin`` [m].

    With ``margin = 0`` touching footprints do not conflict.
    """
    reach = a.radius_xy + b.radius_xy + margin
    dx, dy = pa.x - pb.x, pa.y - pb.y
    if dx * dx + dy * dy >= reach * reach:
        return False
    inside = a.inner_radius_xy + b.inner_radius_xy
    if dx * dx + dy * dy < inside * inside:
        return True  # the discs inside the two footprints overlap: so do their interiors
    if a.shape is Shape.BOX and b.shape is Shape.BOX:
        gap = _polygon_gap(_corners_tuple(a, pa), _corners_tuple(b, pb))
        if gap < 0.0 or (margin > 0.0 and gap < 1e-12):
            return True
        if gap >= margin:
            return False
    distance = footprint_distance(a, pa, b, pb)
    if margin <= 0.0:
        return distance == 0.0 and _interiors_intersect(a, pa, b, pb)
    return distance < margin


def _interiors_intersect(a: ObjectSpec, pa: Pose2, b: ObjectSpec, pb: Pose2) -> bool:
    """Strict overlap test used when the margin is zero (touching is allowed)."""
    if a.shape is Shape.CYLINDER and b.shape is Shape.CYLINDER:
        return math.hypot(pa.x - pb.x, pa.y - pb.y) < 0.5 * (a.size[0] + b.size[0])
    if a.shape is Shape.CYLINDER:
        a, pa, b, pb = b, pb, a, pa
    corners = _corners_tuple(a, pa)
    if b.shape is Shape.CYLINDER:
        r = 0.5 * b.size[0]
        inside = _point_polygon_distance(pb.x, pb.y, corners) == 0.0
        if inside:
            return True
        edge = min(
            _point_segment_distance(pb.x, pb.y, *corners[k], *corners[(k + 1) % 4])
            for k in range(4)
        )
        return edge < r
    return _polygon_gap(corners, _corners_tuple(b, pb)) < 0.0


def outside_distance(
    spec: ObjectSpec, pose: Pose2, x_range: tuple[float, float], y_range: tuple[float, float]
) -> float:
    """How far [m] the footprint sticks out of an axis-aligned rectangle (0 = inside)."""
    if spec.shape is Shape.CYLINDER:
        r = 0.5 * spec.size[0]
        xs = (pose.x - r, pose.x + r)
        ys = (pose.y - r, pose.y + r)
    else:
        corners = _corners_tuple(spec, pose)
        xs = (min(c[0] for c in corners), max(c[0] for c in corners))
        ys = (min(c[1] for c in corners), max(c[1] for c in corners))
    return max(0.0, x_range[0] - xs[0], xs[1] - x_range[1], y_range[0] - ys[0], ys[1] - y_range[1])
