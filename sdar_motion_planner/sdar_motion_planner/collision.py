"""Collision checking of the dual-arm cell with Pinocchio GeometryModel + Coal.

One :class:`CollisionScene` per cell and object set: the fitted primitives of every
arm link and of the 2F-85 (body and linkage, placed for the current finger opening),
the table and one geometry per object are built once (:mod:`.collision_model`). Moving
an object changes its placement, attaching it to a gripper changes its parent joint and
which pairs are active — no rebuild per query. The only contact allowed is between a
gripper and the object it holds.

Single states (:meth:`CollisionScene.in_collision`) go through Pinocchio's broad phase
and Coal. Its cost is bookkeeping, not narrow phase: on the 51-geometry, ~1100-pair
model the broad-phase update alone walks every pair each call (~20 µs of ~40 µs).

Batches (:meth:`CollisionScene.in_collision_batch`, 128 states or more) go through an
exact numpy prefilter first (:mod:`.collision_prefilter`); what it leaves open goes pair
by pair to Coal, so the verdicts are those of
:meth:`CollisionScene.in_collision_exhaustive`. States go in chunks of 512 so that the
temporaries stay in the cache (one pass of 5000 was 1.5–2× slower).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin
from sdar_description.cell import Cell
from sdar_description.gripper import knuckle_at, link_poses, opening_at
from sdar_description.kinematic_tree import KinematicTree, build_tree
from sdar_description.urdf import tree_to_urdf
from sdar_task_planner.arrangement import ObjectSpec, Pose2

from .collision_model import CollisionLayer, to_coal
from .collision_prefilter import Prefilter

# Each object's collision shape starts this far [m] above its base, so that an object
# resting on the table — or held right on it — does not count as touching it. Its top
# stays where the real top is. Object–table pairs are checked without the scene's margin
# (a held object is put down on the table); every other pair of an object keeps it, the
# bottom face included (a held object carried over another).
OBJECT_BASE_GAP = 0.001
# Fewer states than this are checked one by one: a prefilter pass has a fixed cost of ~1.5
# ms in numpy calls (and building it for a new scene state ~2 ms), ~50 single checks.
_PREFILTER_MIN_BATCH = 128
# States per prefilter pass: its temporaries stay in the cache.
_PREFILTER_CHUNK = 512


@dataclass(frozen=True, slots=True)
class Attachment:
    """An object held by an arm: its pose in that arm's TCP frame (4, 4)."""

    arm: str
    object_id: int
    tcp_T_object: npt.NDArray[np.float64]


def object_transform(spec: ObjectSpec, pose: Pose2) -> npt.NDArray[np.float64]:
    """Pose (4, 4) in the `table` frame of the object's centre, resting on the table."""
    c, s = np.cos(pose.theta), np.sin(pose.theta)
    t = np.eye(4)
    t[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    t[:3, 3] = [pose.x, pose.y, 0.5 * spec.height]
    return t


# The 2F-85 linkage's link poses per pad opening (rounded to 1 µm), per gripper
# configuration: every scene of a process shares them (each costs a root search).
_LINKAGE_POSES: dict[int, tuple[Any, dict[float, dict[str, npt.NDArray[np.float64]]]]] = {}


def _linkage_poses(raw: Any) -> dict[float, dict[str, npt.NDArray[np.float64]]]:
    """The shared pose cache of the gripper configuration ``raw`` (kept alive with it)."""
    entry = _LINKAGE_POSES.get(id(raw))
    if entry is None or entry[0] is not raw:
        entry = _LINKAGE_POSES[id(raw)] = (raw, {})
    return entry[1]


class CollisionScene:
    """The cell's collision model with a fixed set of objects.

    Args:
        cell: the cell.
        objects: the objects of the instance (id → spec); their poses are set with
            :meth:`set_object_poses`.
        margin: security margin [m]: geometries closer than this count as colliding.
            Planners use a few millimetres so that discretely checked motions keep a
            buffer between checked states; the plan checker uses 0 (exact contact).
    """

    def __init__(
        self, cell: Cell, objects: Mapping[int, ObjectSpec], *, margin: float = 0.0
    ) -> None:
        self.cell = cell
        self.margin = margin
        self.tree: KinematicTree = build_tree(cell, gripper_joints=False)
        self.model = pin.buildModelFromXML(tree_to_urdf(self.tree, cell.name, mesh_uri=None))
        self.data = self.model.createData()
        self.objects = dict(objects)
        self._arm_q_index = np.array(
            [self.model.joints[self.model.getJointId(n)].idx_q for n in cell.joint_names()]
        )
        # The 2F-85 linkage's primitives ride on tool0, placed for each arm's opening.
        self._linkage = {link.name for link in cell.gripper.linkage}
        self._pose_cache = _linkage_poses(cell.gripper.raw)
        self.q_full = pin.neutral(self.model)
        self._gap = OBJECT_BASE_GAP
        # The shape's centre sits gap/2 above the object's centre (the base is trimmed).
        self._shape_offset = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5 * self._gap]))
        self._fine = CollisionLayer(self, list(self.tree.geoms), margin)
        self._layers = (self._fine,)
        self._prefilter: Prefilter | None = None  # built for a batch, dropped on changes
        # The layer's parts, by their usual names (tests, messages).
        self.geom_model = self._fine.geom_model
        self.geom_data = self._fine.geom_data
        self.pair_index = self._fine.pair_index
        self.object_gid = self._fine.object_gid
        self.attachments: dict[str, Attachment] = {}
        self.poses: dict[int, Pose2] = {}
        self.on_table: set[int] = set()
        # Where each object's geometry was last put on the table (skipped when unchanged),
        # and whether the pairs still have to be switched for the scene state: planners
        # set the state several times per query (detach, poses, attach, fingers), so the
        # switching waits for the next query.
        self._placed: dict[int, Pose2] = {}
        self._pairs_stale = True
        self._fingers: dict[str, float] = {}  # each arm's opening [m] as last placed
        for arm in cell.arms:
            self.set_fingers(arm, cell.gripper.max_opening)
        self._refresh_active_pairs()

    # -- scene state --------------------------------------------------------------------------
    def set_object_poses(self, poses: Mapping[int, Pose2]) -> None:
        """Place objects on the table; objects not named are taken off the scene."""
        for oid in poses:
            if oid not in self.object_gid:
                raise ValueError(f"unknown object id {oid} for this collision scene")
        self.poses = dict(poses)
        self.on_table = {oid for oid in poses if not self._held(oid)}
        for oid, pose in poses.items():
            if self._held(oid) or self._placed.get(oid) == pose:
                continue
            placement = pin.SE3(object_transform(self.objects[oid], pose)) * self._shape_offset
            for layer in self._layers:
                layer.place_on_table(oid, placement)
            self._placed[oid] = pose
        self._refresh_active_pairs()

    def attach(self, arm: str, object_id: int, tcp_T_object: npt.NDArray[np.float64]) -> None:
        """Attach ``object_id`` to ``arm``'s TCP (it leaves the table)."""
        if object_id not in self.object_gid:
            raise ValueError(f"unknown object id {object_id} for this collision scene")
        frame_id = self.model.getFrameId(f"{arm}_tcp")
        frame = self.model.frames[frame_id]
        placement = frame.placement * pin.SE3(np.asarray(tcp_T_object)) * self._shape_offset
        for layer in self._layers:
            layer.attach(object_id, frame_id, placement)
        self._placed.pop(object_id, None)
        self.attachments[arm] = Attachment(arm, object_id, np.asarray(tcp_T_object))
        self.on_table.discard(object_id)
        self._refresh_active_pairs()

    def detach(self, arm: str) -> None:
        """Release what ``arm`` holds (place it with :meth:`set_object_poses`)."""
        held = self.attachments.pop(arm, None)
        if held is not None:
            for layer in self._layers:
                layer.geom_model.geometryObjects[layer.object_gid[held.object_id]].parentJoint = 0
        self._refresh_active_pairs()

    def set_fingers(self, arm: str, opening: float) -> None:
        """Set an arm's finger opening [m] (distance between the pads).

        The 2F-85 linkage's primitives move to where the real links are at that opening.
        """
        g = self.cell.gripper
        key = round(min(max(float(opening), 0.0), g.max_opening), 6)
        if self._fingers.get(arm) == key:
            return
        poses = self._pose_cache.get(key)
        if poses is None:
            lo, hi = self._opening_range()
            knuckle = knuckle_at(g.raw, min(max(key, lo), hi))
            poses = link_poses(g.raw, knuckle)
            self._pose_cache[key] = poses
        self._fine.place_linkage(arm, poses, key)
        self._fingers[arm] = key
        self._prefilter = None

    def _opening_range(self) -> tuple[float, float]:
        """The linkage model's pad openings [m] closed and open."""
        if not hasattr(self, "_openings_lo_hi"):
            g = self.cell.gripper
            self._openings_lo_hi = (opening_at(g.raw, g.knuckle_max), opening_at(g.raw, 0.0))
        return self._openings_lo_hi

    def _held(self, oid: int) -> bool:
        return any(a.object_id == oid for a in self.attachments.values())

    def _refresh_active_pairs(self) -> None:
        """Mark the pairs to be switched for the new scene state (done by the next query)."""
        self._pairs_stale = True
        self._prefilter = None

    def _sync(self) -> None:
        """Switch every layer's pairs for the current scene state, if it changed."""
        if not self._pairs_stale:
            return
        self._pairs_stale = False
        present = dict.fromkeys(self.on_table, True)
        holder = {}
        for att in self.attachments.values():
            present[att.object_id] = True
            holder[att.object_id] = self.cell.arms.index(att.arm)
        for layer in self._layers:
            layer.refresh(present, holder)
        self._prefilter = None

    # -- queries ------------------------------------------------------------------------------
    def full_q(self, q12: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Pinocchio configuration for 12 arm joints [rad] (fingers as last set)."""
        q = self.q_full.copy()
        q[self._arm_q_index] = q12
        return q

    def in_collision(self, q12: npt.ArrayLike) -> bool:
        """True when configuration q12 (12,) [rad] collides (broad phase + Coal)."""
        self._sync()
        q = self.q_full
        q[self._arm_q_index] = q12
        return self._collides(q)

    def _collides(self, q: npt.NDArray[np.float64]) -> bool:
        """Broad phase + Coal narrow phase at a full Pinocchio configuration."""
        self._sync()
        pin.forwardKinematics(self.model, self.data, q)
        return self._fine.collides()

    def in_collision_exhaustive(self, q12: npt.ArrayLike) -> bool:
        """Same as :meth:`in_collision`, every active pair in turn (the tests' reference)."""
        self._sync()
        q = self.q_full
        q[self._arm_q_index] = q12
        return bool(
            pin.computeCollisions(self.model, self.data, self.geom_model, self.geom_data, q, True)
        )

    def colliding_pairs(self, q12: npt.ArrayLike) -> list[tuple[str, str]]:
        """Names of every colliding pair at q12 (for messages)."""
        self._sync()
        q = self.full_q(q12)
        pin.computeCollisions(self.model, self.data, self.geom_model, self.geom_data, q, False)
        out = []
        for k, result in enumerate(self.geom_data.collisionResults):
            if self.geom_data.activeCollisionPairs[k] and result.isCollision():
                pair = self.geom_model.collisionPairs[k]
                out.append(
                    (
                        self.geom_model.geometryObjects[pair.first].name,
                        self.geom_model.geometryObjects[pair.second].name,
                    )
                )
        return out

    def in_collision_batch(self, qs: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """Collision flags (N,) for configurations (N, 12) [rad].

        The same verdicts as :meth:`in_collision_exhaustive`: the numpy prefilter decides
        most states, Coal the pairs it leaves open (a few per cent of the states).
        """
        self._sync()
        qs = np.asarray(qs, dtype=float).reshape(-1, 12)
        full = np.repeat(self.q_full[None, :], len(qs), axis=0)
        full[:, self._arm_q_index] = qs
        if not self._fine.prefilter_ok or len(qs) < _PREFILTER_MIN_BATCH:
            return np.array([self._collides(q) for q in full], dtype=bool)
        if self._prefilter is None:
            self._prefilter = Prefilter(self._fine)
        if self._prefilter.static_hit:
            return np.ones(len(qs), dtype=bool)
        hit = np.zeros(len(qs), dtype=bool)
        states_l, pairs_l = [np.zeros(0, np.intp)], [np.zeros(0, np.intp)]
        for start in range(0, len(qs), _PREFILTER_CHUNK):
            h, st, pr = self._prefilter.classify(full[start : start + _PREFILTER_CHUNK])
            hit[start : start + len(h)] = h
            states_l.append(st + start)
            pairs_l.append(pr)
        states, pairs = np.concatenate(states_l), np.concatenate(pairs_l)
        open_ = ~hit[states]
        states, pairs = states[open_], pairs[open_]
        if len(states):
            order = np.argsort(states, kind="stable")
            states, pairs = states[order], pairs[order]
            cuts = np.flatnonzero(np.diff(states)) + 1
            model, data, gm, gd = self.model, self.data, self.geom_model, self.geom_data
            for group_s, group_k in zip(np.split(states, cuts), np.split(pairs, cuts), strict=True):
                i = int(group_s[0])
                pin.forwardKinematics(model, data, full[i])
                pin.updateGeometryPlacements(model, data, gm, gd)
                hit[i] = any(pin.computeCollision(gm, gd, k) for k in group_k.tolist())
        return hit

    def min_distance(self, q12: npt.ArrayLike) -> float:
        """Smallest distance [m] over the active pairs (negative: penetration)."""
        self._sync()
        q = self.full_q(q12)
        pin.computeDistances(self.model, self.data, self.geom_model, self.geom_data, q)
        dists = [
            r.min_distance
            for k, r in enumerate(self.geom_data.distanceResults)
            if self.geom_data.activeCollisionPairs[k]
        ]
        return float(min(dists)) if dists else float("inf")

    def arm_clearance(self, q12: npt.ArrayLike) -> float:
        """Smallest distance [m] between the two arms (links, grippers, held objects)."""
        q = self.full_q(q12)
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, self.geom_data, q)
        holder = {a.object_id: a.arm for a in self.attachments.values()}
        gid_arm = {gid: arm for gid, (_, arm, _) in self._fine.groups.items() if arm is not None}
        for oid, arm in holder.items():
            gid_arm[self.object_gid[oid]] = arm
        best = float("inf")
        for (a, b), _ in self.pair_index.items():
            if a in gid_arm and b in gid_arm and gid_arm[a] != gid_arm[b]:
                req = coal.DistanceRequest()
                res = coal.DistanceResult()
                d = coal.distance(
                    self.geom_model.geometryObjects[a].geometry,
                    to_coal(self.geom_data.oMg[a]),
                    self.geom_model.geometryObjects[b].geometry,
                    to_coal(self.geom_data.oMg[b]),
                    req,
                    res,
                )
                best = min(best, d)
        return best

    def tcp_pose(self, q12: npt.ArrayLike, arm: str) -> npt.NDArray[np.float64]:
        """TCP pose (4, 4) in the `table` frame."""
        q = self.full_q(q12)
        fid = self.model.getFrameId(f"{arm}_tcp")
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[fid].homogeneous.copy()
