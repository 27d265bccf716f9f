"""The numpy tables the batch prefilter works on, and its geometric kernels.

:class:`ShapeTable` bounds every geometry by a capsule and inscribes one in it;
:class:`KinematicsTable` holds the joints' placements for a vectorised FK
(:meth:`KinematicsTable.joint_frames`); :func:`segment_distance` and :func:`gather`
work on components laid out as (rows, 3, states).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin

if TYPE_CHECKING:
    from .collision_model import CollisionLayer

Vec3 = tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]


def segment_distance(
    p0: Vec3, u0: Vec3, h0: npt.NDArray[np.float64], p1: Vec3, u1: Vec3, h1: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """Distances (K,) between segments ``p + t u``, ``|t| <= h`` (``u`` unit), by component.

    The closest points of the convex problem (Ericson, Real-Time Collision Detection
    5.1.9): the unconstrained ``s``, clamped; ``t`` for it, clamped; ``s`` again.
    """
    rx, ry, rz = p0[0] - p1[0], p0[1] - p1[1], p0[2] - p1[2]
    b = u0[0] * u1[0] + u0[1] * u1[1] + u0[2] * u1[2]
    c = u0[0] * rx + u0[1] * ry + u0[2] * rz
    f = u1[0] * rx + u1[1] * ry + u1[2] * rz
    den = 1.0 - b * b
    s = np.divide(b * f - c, den, out=np.zeros_like(den), where=den > 1e-12)
    s = np.clip(s, -h0, h0)
    t = np.clip(b * s + f, -h1, h1)
    s = np.clip(b * t - c, -h0, h0)
    dx = rx + s * u0[0] - t * u1[0]
    dy = ry + s * u0[1] - t * u1[1]
    dz = rz + s * u0[2] - t * u1[2]
    return np.sqrt(dx * dx + dy * dy + dz * dz)


@dataclass(frozen=True, slots=True)
class KinematicsTable:
    """The model's joints for the prefilter's FK: all revolute about their z axis.

    ``joint_cols[j][k]``: (parent column, sign) when column k of joint j's placement
    rotation is a signed column of the identity (always, on this URDF), else None.
    """

    nj: int
    parents: npt.NDArray[np.intp]
    q_index: npt.NDArray[np.intp]
    joint_rot: npt.NDArray[np.float64]  # (nj, 3, 3)
    joint_pos: npt.NDArray[np.float64]  # (nj, 3) [m]
    joint_cols: list[list[tuple[int, float] | None]]

    @classmethod
    def of(cls, model: pin.Model) -> KinematicsTable:
        """The table of ``model``'s joints."""
        joint_rot = np.array([m.rotation for m in model.jointPlacements])
        joint_cols = []
        for jr in joint_rot:
            cols: list[tuple[int, float] | None] = []
            for col in range(3):
                nz = np.flatnonzero(np.abs(jr[:, col]) > 1e-15)
                unit = len(nz) == 1 and abs(abs(jr[nz[0], col]) - 1.0) < 1e-15
                cols.append((int(nz[0]), float(np.sign(jr[nz[0], col]))) if unit else None)
            joint_cols.append(cols)
        return cls(
            nj=model.njoints,
            parents=np.array(model.parents),
            q_index=np.array([model.joints[j].idx_q for j in range(model.njoints)]),
            joint_rot=joint_rot,
            joint_pos=np.array([m.translation for m in model.jointPlacements]),
            joint_cols=joint_cols,
        )

    def joint_frames(self, q: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Joint frames at q (N, nq): (nj, 4, 3, N), [j, k] column k of [R | p] [m]."""
        n = len(q)
        frames = np.empty((self.nj, 4, 3, n))
        frames[0, :3] = np.eye(3)[:, :, None]
        frames[0, 3] = 0.0
        qt = np.ascontiguousarray(q.T)
        for j in range(1, self.nj):
            parent = frames[self.parents[j]]
            jp = self.joint_pos[j]
            p = frames[j, 3]
            p[...] = parent[3]
            for k in range(3):
                if jp[k] != 0.0:
                    p += parent[k] * jp[k]
            cols = []
            for col, perm in enumerate(self.joint_cols[j]):
                if perm is not None:
                    cols.append(parent[perm[0]] if perm[1] > 0 else -parent[perm[0]])
                else:
                    jr = self.joint_rot[j][:, col]
                    cols.append(parent[0] * jr[0] + parent[1] * jr[1] + parent[2] * jr[2])
            angle = qt[self.q_index[j]]
            c, s = np.cos(angle), np.sin(angle)
            np.multiply(cols[0], c, out=frames[j, 0])
            frames[j, 0] += cols[1] * s
            np.multiply(cols[1], c, out=frames[j, 1])
            frames[j, 1] -= cols[0] * s
            frames[j, 2] = cols[2]
        return frames


@dataclass(frozen=True, slots=True)
class ShapeTable:
    """Per geometry (G,): a bounding and an inscribed capsule in the geometry's frame.

    ``axis`` (G, 3) is the capsules' direction (a box's longest side); ``half`` and
    ``radius`` bound the shape, ``half_in`` and ``radius_in`` lie inside it [m].
    """

    axis: npt.NDArray[np.float64]
    half: npt.NDArray[np.float64]
    radius: npt.NDArray[np.float64]
    half_in: npt.NDArray[np.float64]
    radius_in: npt.NDArray[np.float64]
    extent: npt.NDArray[np.float64]  # (G, 3) box half sizes, 0 for the others
    is_box: npt.NDArray[np.bool_]
    is_object: npt.NDArray[np.bool_]
    is_linkage: npt.NDArray[np.bool_]  # 2F-85 linkage primitives (on tool0)
    alone: npt.NDArray[np.bool_]  # a cluster of its own (long upper-arm capsules)

    @classmethod
    def of(cls, layer: CollisionLayer) -> ShapeTable:
        """The table of ``layer``'s geometries, in geometry id order."""
        objects = layer.geom_model.geometryObjects
        n = len(objects)
        axis = np.zeros((n, 3))
        half, radius, half_in, radius_in = (np.zeros(n) for _ in range(4))
        extent = np.zeros((n, 3))
        is_box = np.zeros(n, dtype=bool)
        for g, go in enumerate(objects):
            shape = go.geometry
            k = 2
            if isinstance(shape, coal.Capsule):
                half[g] = half_in[g] = shape.halfLength
                radius[g] = radius_in[g] = shape.radius
            elif isinstance(shape, coal.Box):
                is_box[g] = True
                h = np.asarray(shape.halfSide, dtype=float)
                extent[g] = h
                k = int(np.argmax(h))
                o1, o2 = (i for i in range(3) if i != k)
                half[g], radius[g] = h[k], float(np.hypot(h[o1], h[o2]))
                radius_in[g] = min(h[o1], h[o2])
                half_in[g] = max(h[k] - radius_in[g], 0.0)
            elif isinstance(shape, coal.Cylinder):
                half[g], radius[g] = shape.halfLength, shape.radius
                radius_in[g] = min(shape.radius, shape.halfLength)
                half_in[g] = shape.halfLength - radius_in[g]
            else:
                raise ValueError(
                    f"collision prefilter: expected capsules, boxes and cylinders, "
                    f"got {type(shape).__name__} for {go.name}"
                )
            axis[g, k] = 1.0
        groups = [layer.groups[g] for g in range(n)]
        return cls(
            axis=axis,
            half=half,
            radius=radius,
            half_in=half_in,
            radius_in=radius_in,
            extent=extent,
            is_box=is_box,
            is_object=np.array([grp == "object" for grp, _, _ in groups]),
            is_linkage=np.array(
                [grp == "gripper" and link.endswith("tool0") for grp, _, link in groups]
            ),
            alone=np.array(["upper_arm" in link for _, _, link in groups]),
        )


def gather(
    a: npt.NDArray[np.float64], rows: npt.NDArray[np.intp], states: npt.NDArray[np.intp]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """``a[rows[i], :, states[i]]`` for ``a`` (R, 3, N), as its three components (K,)."""
    n = a.shape[2]
    flat = a.reshape(-1)
    base = rows * (3 * n) + states
    return flat.take(base), flat.take(base + n), flat.take(base + 2 * n)
