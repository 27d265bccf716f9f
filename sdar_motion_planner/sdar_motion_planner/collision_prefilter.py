"""The exact numpy prefilter of :meth:`.collision.CollisionScene.in_collision_batch`.

:class:`Prefilter`: vectorised FK; every geometry bounded by a capsule and containing
one; the table as a slab (exact AABB test on its faces), the objects behind their common
AABB (the zone), pairs far apart in the chain behind cluster spheres, near ones one by
one; then a segment–segment distance decides a pair free (bounding capsules apart by more
than its margin) or colliding (inscribed ones, or two capsules, closer). Bounds within
10 µm of the margin decide nothing. What is left (a few per cent of the states on the
micro-benchmark) goes pair by pair to Coal.

Tried and not kept: a coarse layer of one capsule per link in front of the fine
primitives (it hit 48 % and 85 % of the time on the micro-benchmark and on planned
trajectories, and made the check slower); per-body spheres for pairs of one arm a few
joints apart (wrist 1 and the gripper always overlap: ~110 candidates a state, against
~10 tested one by one); gathers with mixed fancy indexing (``a[rows, :, states]``,
several times slower than ``take`` on a flat view); einsum and broadcast-and-sum for the
3×3 products (the FK alone cost ~16 µs a state under load; per-joint BLAS products and
the signed-permutation placements of this URDF bring it to a few µs); the prefilter for
single states or small batches (a pass costs ~1.5 ms in numpy calls whatever its size).
Not tried yet:
proving pairs that can never collide (wrist 1 against the gripper stays ≥ 13 mm apart
over sampled joint ranges) and dropping them; a top-level arm-against-arm test (only 6 %
of the micro-benchmark's states bring two clusters of different arms near).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .collision_bounds import gather, segment_distance
from .collision_model import to_coal

if TYPE_CHECKING:
    from .collision_model import CollisionLayer

# A bound within this distance [m] of a pair's margin decides nothing: the pair goes to
# Coal (whose GJK tolerance is 1e-6 m), so the prefilter can only agree with it.
_PREFILTER_BAND = 1e-5
# Two geometries of one arm at most this many joints apart are always near one another
# (wrist 1 and the gripper): their pairs are tested one by one, not behind a cluster.
_NEAR_JOINTS = 3


class Prefilter:
    """Decides most (state, pair) combinations of a batch in numpy, exactly.

    Every geometry is bounded by a capsule (capsules: itself; boxes and cylinders: around
    the longest axis) and contains one (the inscribed capsule). A pair whose bounding
    capsules are farther apart than its margin is free; two capsules closer than it, or
    two inscribed capsules, collide; an axis-aligned static box (the table) is tested
    against each moving geometry's exact world AABB, the separating axes being its faces.
    Only what none of these decides goes to Coal. Hierarchy, so that few elements reach
    the segment test: moving geometries against the objects' common AABB first, clusters
    (joint bodies, the linkage, each upper-arm capsule, each held object) for pairs far
    apart in the chain, single pairs only where the chain keeps them near.

    Built from the layer's geometry model, pair activity and placements as they are; the
    scene throws it away whenever one of them changes.
    """

    def __init__(self, layer: CollisionLayer) -> None:
        gm = layer.geom_model
        shapes = layer.shape_table()
        kin = layer.kinematics_table()
        self.kin, self.nj = kin, kin.nj
        n_geoms = len(gm.geometryObjects)
        self.n_geoms = n_geoms
        objects = gm.geometryObjects
        joint = np.array([go.parentJoint for go in objects])
        # Internal order: static geometries first, then joint by joint, boxes last in each
        # joint's block, so that each block is a slice.
        order = np.lexsort((shapes.is_box, joint))
        inverse = np.empty_like(order)
        inverse[order] = np.arange(n_geoms)
        joint = joint[order]
        placements = [objects[int(g)].placement for g in order]
        pos = np.array([m.translation for m in placements])
        rot = np.array([m.rotation for m in placements])
        axis = np.einsum("gij,gj->gi", rot, shapes.axis[order])
        half, radius = shapes.half[order], shapes.radius[order]
        half_in, radius_in = shapes.half_in[order], shapes.radius_in[order]
        extent, is_box = shapes.extent[order], shapes.is_box[order]
        is_object, is_linkage = shapes.is_object[order], shapes.is_linkage[order]
        self.half, self.radius, self.half_in, self.radius_in = half, radius, half_in, radius_in
        self.sphere = half + radius
        self.exact = (half_in == half) & (radius_in == radius)  # capsules
        static = joint == 0
        self.n_static = n_static = int(static.sum())
        self.moving = np.arange(n_static, n_geoms)
        m_pos = np.arange(n_geoms) - n_static  # negative: static
        self.m_pos = m_pos
        # Static world AABBs; static boxes square with the world are slabs (the table);
        # static objects form the zone.
        box_e = np.einsum("gij,gj->gi", np.abs(rot), extent)
        cap_e = half[:, None] * np.abs(axis) + radius[:, None]
        e = np.where(is_box[:, None], box_e, cap_e)
        lo, hi = pos - e, pos + e
        square = np.abs(rot - np.eye(3)).max(axis=(1, 2)) <= 1e-12
        zone = static & is_object
        slab = static & is_box & square & ~zone
        # Active pairs, the moving geometry first.
        active = np.flatnonzero(layer._active)
        first, second = inverse[layer.pair_ab[active, 0]], inverse[layer.pair_ab[active, 1]]
        swap = joint[first] == 0
        a, b = np.where(swap, second, first), np.where(swap, first, second)
        margin = layer.pair_margin[active]
        fixed = joint[a] == 0
        # Pairs of static geometries hold for every state: Coal where their AABBs meet.
        reach = margin[fixed][:, None] + _PREFILTER_BAND
        meet = ((lo[a[fixed]] - reach < hi[b[fixed]]) & (lo[b[fixed]] - reach < hi[a[fixed]])).all(
            1
        )
        self.static_hit = any(
            _collide_static(gm, layer.geom_data, int(k)) for k in active[fixed][meet]
        )
        keep = ~fixed
        self.pair_id, self.a, self.b = active[keep], a[keep], b[keep]
        margin = margin[keep]
        self.free_at = margin + _PREFILTER_BAND  # bounds above this: free
        self.hit_at = margin - _PREFILTER_BAND  # below this: collision
        a, b = self.a, self.b
        # Per joint block: the rows that map the joint frame [R | p] to its geometries'
        # centres, axes and (boxes) axes; the rows of extents.
        self.per_joint = []
        rows_c = np.hstack([pos, np.ones((n_geoms, 1))])
        rows_u = np.hstack([axis, np.zeros((n_geoms, 1))])
        rows_box = np.zeros((n_geoms, 3, 4))
        rows_box[:, :, :3] = rot.transpose(0, 2, 1)  # a box's three axes
        bounds = np.flatnonzero(np.diff(joint)) + 1
        for start, stop in zip(np.r_[0, bounds], np.r_[bounds, n_geoms], strict=True):
            j = int(joint[start])
            if j == 0:
                continue
            box_start = start + int(np.argmax(is_box[start:stop])) if is_box[stop - 1] else stop
            self.per_joint.append(
                (
                    j,
                    int(start),
                    int(stop),
                    rows_c[start:stop],
                    rows_u[start:stop],
                    rows_box[box_start:stop].reshape(-1, 4) if box_start < stop else None,
                    box_start,
                    extent[box_start:stop],
                )
            )
        self.static_centre = pos[:n_static][:, :, None]
        self.static_axis = axis[:n_static][:, :, None]
        # Slab pairs, per slab: moving rows (None: all of them), pair slots, centre, half.
        self.slabs = []
        for box in np.flatnonzero(slab):
            slots = np.flatnonzero(b == box)
            if not len(slots):
                continue
            rows = m_pos[a[slots]]
            if np.array_equal(rows, np.arange(len(self.moving))):
                rows = None
            self.slabs.append((rows, slots, 0.5 * (lo[box] + hi[box]), 0.5 * (hi[box] - lo[box])))
        # Zone pairs: a table (moving geometry, object) -> pair slot.
        zone_pairs = np.flatnonzero(zone[b])
        # Objects off the scene (no active pair) keep stale placements: not in the zone.
        self.zone_geoms = np.unique(b[zone_pairs])
        z_index = np.full(n_geoms, -1)
        z_index[self.zone_geoms] = np.arange(len(self.zone_geoms))
        self.zone_slot = np.full((len(self.moving), len(self.zone_geoms)), -1)
        self.zone_slot[m_pos[a[zone_pairs]], z_index[b[zone_pairs]]] = zone_pairs
        self.zone_has = (self.zone_slot >= 0).any(1)
        if len(zone_pairs):
            reach = self.free_at[zone_pairs].max()
            self.zone_lo = lo[self.zone_geoms].min(0) - reach
            self.zone_hi = hi[self.zone_geoms].max(0) + reach
            self.zone_glo = lo[self.zone_geoms].T[:, None, :] - reach  # (3, 1, Z)
            self.zone_ghi = hi[self.zone_geoms].T[:, None, :] + reach
        else:
            self.zone_geoms = self.zone_geoms[:0]
        # Remaining pairs (moving or other static geometries): near ones one by one, the
        # rest behind clusters.
        rest = np.flatnonzero(~slab[b] & ~zone[b])
        ja, jb = joint[a[rest]], joint[b[rest]]
        depth, root = layer.joint_depth, layer.joint_root
        near = (jb > 0) & (root[ja] == root[jb]) & (np.abs(depth[ja] - depth[jb]) <= _NEAR_JOINTS)
        self.near = rest[near]
        far = rest[~near]
        # Clusters: static geometries, upper-arm capsules and held objects alone, the
        # linkage together, every other body by its joint.
        alone = shapes.alone[order] | static | is_object
        key = np.where(alone, 2 * self.nj + np.arange(n_geoms), 0)
        key = np.where(key == 0, joint * 2 + is_linkage, key)
        in_cluster = ~slab & ~zone
        _, cluster = np.unique(np.where(in_cluster, key, -1), return_inverse=True)
        cluster = cluster - (0 if in_cluster.all() else 1)  # -1: slab and zone geometries
        n_cl = int(cluster.max()) + 1 if in_cluster.any() else 0
        members = np.argsort(np.where(cluster < 0, n_geoms, cluster), kind="stable")[
            : int(in_cluster.sum())
        ]
        first_member = np.flatnonzero(np.r_[True, np.diff(cluster[members]) != 0])
        c, r = pos[members], self.sphere[members]
        lo_c = np.minimum.reduceat(c - r[:, None], first_member) if n_cl else np.zeros((0, 3))
        hi_c = np.maximum.reduceat(c + r[:, None], first_member) if n_cl else np.zeros((0, 3))
        self.cl_joint = joint[members[first_member]]
        self.cl_centre = 0.5 * (lo_c + hi_c)
        spread = np.sqrt(((c - self.cl_centre[cluster[members]]) ** 2).sum(1)) + r
        cl_radius = np.maximum.reduceat(spread, first_member) if n_cl else np.zeros(0)
        ca, cb = cluster[a[far]], cluster[b[far]]
        ca, cb = np.minimum(ca, cb), np.maximum(ca, cb)
        order = np.argsort(ca * max(n_cl, 1) + cb, kind="stable")
        far, ca, cb = far[order], ca[order], cb[order]
        starts = (
            np.flatnonzero(np.r_[True, (np.diff(ca) != 0) | (np.diff(cb) != 0)])
            if len(far)
            else np.zeros(0, int)
        )
        self.cl_a, self.cl_b = ca[starts], cb[starts]
        self.cl_count = np.diff(np.r_[starts, len(far)])
        reach = np.maximum.reduceat(self.free_at[far], starts) if len(far) else np.zeros(0)
        # One list of sphere tests over [moving geometries, clusters]: the near pairs one
        # by one, then the cluster pairs; each test passed names its pair slots.
        n_mov = len(self.moving)
        pad = 1e-4  # float32 rounding of coordinates within a few metres
        self.sphere_a = np.concatenate([m_pos[a[self.near]], n_mov + self.cl_a]).astype(int)
        self.sphere_b = np.concatenate([m_pos[b[self.near]], n_mov + self.cl_b]).astype(int)
        near_r = (self.sphere[a] + self.sphere[b] + self.free_at)[self.near]
        cl_r = cl_radius[self.cl_a] + cl_radius[self.cl_b] + reach
        self.sphere_limit = ((np.concatenate([near_r, cl_r]) + pad) ** 2).astype(np.float32)
        self.test_count = np.concatenate([np.ones(len(self.near), int), self.cl_count])
        self.test_pairs = np.concatenate([self.near, far]).astype(int)
        self.test_start = np.cumsum(self.test_count) - self.test_count

    # -- per batch ----------------------------------------------------------------------------
    def classify(
        self, q: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.intp], npt.NDArray[np.intp]]:
        """States that certainly collide (N,), and the undecided (state, pair id) lists."""
        n = len(q)
        frames = self.kin.joint_frames(q)
        # Every geometry's bounding-segment centre and axis (G, 3, N); the moving
        # geometries' world AABB half sizes (M, 3, N). A matrix product per joint block.
        centre = np.empty((self.n_geoms, 3, n))
        direction = np.empty((self.n_geoms, 3, n))
        ns = self.n_static
        centre[:ns] = self.static_centre
        direction[:ns] = self.static_axis
        e = np.empty((len(self.moving), 3, n))
        flat_c, flat_u = centre.reshape(self.n_geoms, -1), direction.reshape(self.n_geoms, -1)
        for j, start, stop, rows_c, rows_u, rows_box, box_start, ext in self.per_joint:
            fj = frames[j].reshape(4, -1)
            np.dot(rows_c, fj, out=flat_c[start:stop])
            np.dot(rows_u, fj, out=flat_u[start:stop])
            blk = e[start - ns : stop - ns]
            np.multiply(np.abs(direction[start:stop]), self.half[start:stop, None, None], out=blk)
            blk += self.radius[start:stop, None, None]
            if rows_box is not None:
                cols = np.abs(np.dot(rows_box, fj)).reshape(len(ext), 3, 3, n)
                e[box_start - ns : stop - ns] = (cols * ext[:, :, None, None]).sum(1)
        c = centre[ns:]
        hit = np.zeros(n, bool)
        undecided_s: list[npt.NDArray[np.intp]] = []
        undecided_k: list[npt.NDArray[np.intp]] = []
        seg_s: list[npt.NDArray[np.intp]] = []  # candidates for the segment test
        seg_k: list[npt.NDArray[np.intp]] = []
        for rows, slots, box_c, box_h in self.slabs:
            cc = c if rows is None else c[rows]
            ee = e if rows is None else e[rows]
            gap = np.abs(cc - box_c[:, None]) - box_h[:, None] - ee
            r_idx, s_idx = np.nonzero((gap < self.free_at[slots][:, None, None]).all(1))
            if len(s_idx):
                k = slots[r_idx]
                g = self.a[k]
                cx, cy, cz = gather(centre, g, s_idx)
                ux, uy, uz = gather(direction, g, s_idx)
                reach = np.maximum(self.radius_in[g] + self.hit_at[k], 0.0) ** 2
                inside = np.zeros(len(k), bool)
                for sign in (-1.0, 1.0):
                    t = sign * self.half_in[g]
                    d2 = np.zeros(len(k))
                    for p, u, i in ((cx, ux, 0), (cy, uy, 1), (cz, uz, 2)):
                        out = np.maximum(np.abs(p + t * u - box_c[i]) - box_h[i], 0.0)
                        d2 += out * out
                    inside |= d2 < reach
                hit[s_idx[inside]] = True
                undecided_s.append(s_idx[~inside])
                undecided_k.append(k[~inside])
        if len(self.zone_geoms):
            inz = ((c + e) > self.zone_lo[:, None]).all(1)
            inz &= ((c - e) < self.zone_hi[:, None]).all(1)
            inz &= self.zone_has[:, None]
            m_idx, s_idx = np.nonzero(inz)
            if len(s_idx):
                ck = np.stack(gather(centre, m_idx + ns, s_idx))[:, :, None]
                ek = np.stack(gather(e, m_idx, s_idx))[:, :, None]
                over = ((ck + ek) > self.zone_glo).all(0) & ((ck - ek) < self.zone_ghi).all(0)
                slot = self.zone_slot[m_idx]
                over &= slot >= 0
                i, z = np.nonzero(over)
                seg_s.append(s_idx[i])
                seg_k.append(slot[i, z])
        if len(self.sphere_a):
            # Bounding spheres of the moving geometries, then of the clusters (float32,
            # the limits padded for its rounding).
            n_mov = len(self.moving)
            spheres = np.empty((n_mov + len(self.cl_joint), 3, n), np.float32)
            spheres[:n_mov] = c
            if len(self.cl_joint):
                fc = frames[self.cl_joint]
                cl = fc[:, 3].copy()
                for k in range(3):
                    cl += fc[:, k] * self.cl_centre[:, None, k, None]
                spheres[n_mov:] = cl
            d = spheres[self.sphere_a] - spheres[self.sphere_b]
            d = d[:, 0] ** 2 + d[:, 1] ** 2 + d[:, 2] ** 2
            t_idx, s_idx = np.nonzero(d < self.sphere_limit[:, None])
            if len(s_idx):
                single = t_idx < len(self.near)  # a near pair's own sphere test
                seg_s.append(s_idx[single])
                seg_k.append(self.near[t_idx[single]])
                t_idx, s_idx = t_idx[~single], s_idx[~single]
                cnt = self.test_count[t_idx]
                ss = np.repeat(s_idx, cnt)
                off = np.repeat(self.test_start[t_idx] - (np.cumsum(cnt) - cnt), cnt)
                k = self.test_pairs[off + np.arange(len(ss))]
                ga, gb = self.a[k], self.b[k]
                ax, ay, az = gather(centre, ga, ss)
                bx, by, bz = gather(centre, gb, ss)
                reach = self.sphere[ga] + self.sphere[gb] + self.free_at[k]
                keep = (ax - bx) ** 2 + (ay - by) ** 2 + (az - bz) ** 2 < reach * reach
                seg_s.append(ss[keep])
                seg_k.append(k[keep])
        if seg_s:
            ss, k = np.concatenate(seg_s), np.concatenate(seg_k)
            ga, gb = self.a[k], self.b[k]
            pa, ua = gather(centre, ga, ss), gather(direction, ga, ss)
            pb, ub = gather(centre, gb, ss), gather(direction, gb, ss)
            dist = segment_distance(pa, ua, self.half[ga], pb, ub, self.half[gb])
            dist -= self.radius[ga] + self.radius[gb]
            free = dist > self.free_at[k]
            exact = self.exact[ga] & self.exact[gb]
            col = exact & (dist < self.hit_at[k])
            i = np.flatnonzero(~free & ~exact)
            if len(i):
                ga_i, gb_i = ga[i], gb[i]
                inner = segment_distance(
                    tuple(x[i] for x in pa),
                    tuple(x[i] for x in ua),
                    self.half_in[ga_i],
                    tuple(x[i] for x in pb),
                    tuple(x[i] for x in ub),
                    self.half_in[gb_i],
                )
                col[i] = inner - self.radius_in[ga_i] - self.radius_in[gb_i] < self.hit_at[k[i]]
            hit[ss[col]] = True
            open_ = ~free & ~col
            undecided_s.append(ss[open_])
            undecided_k.append(k[open_])
        if undecided_s:
            us, uk = np.concatenate(undecided_s), np.concatenate(undecided_k)
        else:
            us = uk = np.zeros(0, np.intp)
        return hit, us, self.pair_id[uk]


def _collide_static(gm: pin.GeometryModel, gd: pin.GeometryData, pair: int) -> bool:
    """Coal's verdict on a pair of geometries that do not move with the joints."""
    p = gm.collisionPairs[pair]
    ga, gb = gm.geometryObjects[p.first], gm.geometryObjects[p.second]
    result = coal.CollisionResult()
    coal.collide(
        ga.geometry,
        to_coal(ga.placement),
        gb.geometry,
        to_coal(gb.placement),
        gd.collisionRequests[pair],
        result,
    )
    return result.isCollision()
