"""The collision scene's geometry: one Pinocchio GeometryModel and its pairs.

:class:`CollisionLayer` holds the fitted primitives of both arms and grippers, the table
and one geometry per object over the scene's kinematic model, the pairs that may ever
collide, the rule that switches them for the scene state
(:meth:`CollisionLayer.refresh`) and Pinocchio's broad phase.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin
from sdar_description.cell import ARM_LINKS, rpy_matrix
from sdar_description.kinematic_tree import Geom, capsule_frame
from sdar_task_planner.arrangement import ObjectSpec, Shape

from .collision_bounds import KinematicsTable, ShapeTable

if TYPE_CHECKING:
    from .collision import CollisionScene

# An arm's links in chain order (ur_description names); the gripper comes after them.
CHAIN = ARM_LINKS


def _object_geometry(spec: ObjectSpec, gap: float) -> coal.CollisionGeometry:
    h = spec.height - gap
    if spec.shape is Shape.CYLINDER:
        return coal.Cylinder(0.5 * spec.size[0], h)
    return coal.Box(spec.size[0], spec.size[1], h)


def _link_index(link: str) -> int:
    """Position along the arm's chain: base 0 … wrist 3 6, gripper 7 (-1: no arm)."""
    for k, key in enumerate(CHAIN):
        if key in link:
            return k
    return 7 if ("robotiq" in link or "tool0" in link) else -1


def _pair_possible(ga: tuple[str, str | None, str], gb: tuple[str, str | None, str]) -> bool:
    """Whether two geometries (group, arm, link) may ever be checked against each other."""
    (group_a, arm_a, link_a), (group_b, arm_b, link_b) = ga, gb
    if group_a == "object" and group_b == "object":
        return True  # a held object against the others
    if "table" in (group_a, group_b):
        other, other_link = (group_b, link_b) if group_a == "table" else (group_a, link_a)
        # The base and shoulder sit on the table by design.
        return other == "object" or _link_index(other_link) >= 2
    if "object" in (group_a, group_b):
        return True
    if arm_a != arm_b:
        return True
    # Same arm: links at least three apart in the chain can collide.
    return abs(_link_index(link_a) - _link_index(link_b)) >= 3


class CollisionLayer:
    """One Pinocchio GeometryModel over the scene's kinematic model.

    It holds primitives, table and objects, their pairs, the pair-activity rule and a
    broad phase.
    """

    def __init__(self, scene: CollisionScene, geoms: list[Geom], margin: float) -> None:
        self.scene = scene
        model = scene.model
        self.geom_model = pin.GeometryModel()
        self.groups: dict[int, tuple[str, str | None, str]] = {}  # gid -> (group, arm, link)
        self.moving: dict[str, list[tuple[int, str, pin.SE3, pin.SE3]]] = {
            arm: [] for arm in scene.cell.arms
        }
        # Linkage placements per (arm, opening): openings repeat all through a plan.
        self._linkage_cache: dict[tuple[str, float], list[tuple[int, pin.SE3]]] = {}
        for geom in geoms:
            self._add_geom(geom)
        self.object_gid: dict[int, int] = {}
        for oid, spec in sorted(scene.objects.items()):
            gobj = pin.GeometryObject(
                f"object_{oid}", 0, 0, pin.SE3.Identity(), _object_geometry(spec, scene._gap)
            )
            gid = self.geom_model.addGeometryObject(gobj)
            self.object_gid[oid] = gid
            self.groups[gid] = ("object", None, "table")
        gids = sorted(self.groups)
        self.pair_index: dict[tuple[int, int], int] = {}
        for i, a in enumerate(gids):
            for b in gids[i + 1 :]:
                if _pair_possible(self.groups[a], self.groups[b]):
                    self.pair_index[(a, b)] = len(self.pair_index)
                    self.geom_model.addCollisionPair(pin.CollisionPair(a, b))
        self.geom_data = pin.GeometryData(self.geom_model)
        for (a, b), k in self.pair_index.items():
            on_table = {self.groups[a][0], self.groups[b][0]} == {"object", "table"}
            self.geom_data.collisionRequests[k].security_margin = 0.0 if on_table else margin
        # Broad phase over the geometry AABBs; it honours the active-pair mask. With a
        # few dozen geometries, testing every AABB pair (Coal's naive manager) beats
        # maintaining a dynamic AABB tree.
        self.broadphase = pin.BroadPhaseManager_NaiveCollisionManager(
            model, self.geom_model, self.geom_data
        )
        # Called directly (placements, broad-phase update, collide) rather than through
        # pin.computeCollisions, whose Python overload dispatch costs a fifth of the check.
        self.callback = pin.CollisionCallBackDefault(self.geom_model, self.geom_data, True)
        self._pair_tables()

    def _add_geom(self, geom: Geom) -> None:
        model = self.scene.model
        frame_id = model.getFrameId(geom.link)
        frame = model.frames[frame_id]
        if geom.kind == "capsule":
            centre, rot, radius, length = capsule_frame(geom.params)
            shape: coal.CollisionGeometry = coal.Capsule(radius, length)
            local = pin.SE3(rot, centre)
        else:
            shape = coal.Box(*geom.params)
            local = pin.SE3(rpy_matrix(geom.rpy), np.asarray(geom.xyz))
        gobj = pin.GeometryObject(
            geom.name, frame.parentJoint, frame_id, frame.placement * local, shape
        )
        gid = self.geom_model.addGeometryObject(gobj)
        self.groups[gid] = (geom.group, geom.arm, geom.link)
        if geom.source in self.scene._linkage:
            # frame is tool0: the placement is set per opening by place_linkage.
            self.moving[geom.arm].append((gid, geom.source, frame.placement, local))

    def _pair_tables(self) -> None:
        """Per-pair facts the activity rule needs, as arrays (built once)."""
        obj_index = {gid: k for k, gid in enumerate(self.object_gid.values())}
        self.object_order = list(self.object_gid)
        n = len(self.pair_index)
        self._pair_obj = np.full((n, 2), -1, dtype=int)
        self._pair_other_group = np.zeros(n, dtype=int)  # 0 table, 1 gripper, 2 other
        self._pair_other_arm = np.full(n, -1, dtype=int)
        arms = self.scene.cell.arms
        for (a, b), k in self.pair_index.items():
            self._pair_obj[k] = [obj_index.get(a, -1), obj_index.get(b, -1)]
            other = b if a in obj_index else a
            group, arm, _ = self.groups[other]
            self._pair_other_group[k] = {"table": 0, "gripper": 1}.get(group, 2)
            self._pair_other_arm[k] = arms.index(arm) if arm in arms else -1
        self._active = np.ones(n, dtype=bool)
        self.pair_ab = np.zeros((n, 2), dtype=int)
        for (a, b), k in self.pair_index.items():
            self.pair_ab[k] = a, b
        self.pair_margin = np.array([r.security_margin for r in self.geom_data.collisionRequests])
        model = self.scene.model
        self.joint_depth = np.zeros(model.njoints, dtype=int)
        self.joint_root = np.zeros(model.njoints, dtype=int)
        for j in range(1, model.njoints):
            parent = model.parents[j]
            self.joint_depth[j] = self.joint_depth[parent] + 1
            self.joint_root[j] = j if parent == 0 else self.joint_root[parent]
        self._shapes: ShapeTable | None = None
        self._kinematics: KinematicsTable | None = None
        # The prefilter's kinematics turns every joint about its z axis (the URDF's).
        self.prefilter_ok = all(
            model.joints[j].shortname() == "JointModelRZ" for j in range(1, model.njoints)
        )

    def kinematics_table(self) -> KinematicsTable:
        """The prefilter's facts about the model's joints (built once)."""
        if self._kinematics is None:
            self._kinematics = KinematicsTable.of(self.scene.model)
        return self._kinematics

    def shape_table(self) -> ShapeTable:
        """The prefilter's facts about each geometry's shape (built once)."""
        if self._shapes is None:
            self._shapes = ShapeTable.of(self)
        return self._shapes

    # -- scene state --------------------------------------------------------------------------
    def place_on_table(self, oid: int, placement: pin.SE3) -> None:
        """Put object ``oid``'s geometry at ``placement`` in the `table` frame."""
        gobj = self.geom_model.geometryObjects[self.object_gid[oid]]
        gobj.parentJoint = 0
        gobj.parentFrame = 0
        gobj.placement = placement

    def attach(self, oid: int, frame_id: int, placement: pin.SE3) -> None:
        """Hang object ``oid``'s geometry on ``frame_id``'s joint, at ``placement`` in it."""
        gobj = self.geom_model.geometryObjects[self.object_gid[oid]]
        gobj.parentJoint = self.scene.model.frames[frame_id].parentJoint
        gobj.parentFrame = frame_id
        gobj.placement = placement

    def place_linkage(
        self, arm: str, poses: Mapping[str, npt.NDArray[np.float64]], opening: float
    ) -> None:
        """Place ``arm``'s linkage primitives for ``opening`` (placements cached per opening)."""
        placed = self._linkage_cache.get((arm, opening))
        if placed is None:
            placed = self._linkage_cache[(arm, opening)] = [
                (gid, tool0 * pin.SE3(poses[source]) * local)
                for gid, source, tool0, local in self.moving[arm]
            ]
        objs = self.geom_model.geometryObjects
        for gid, placement in placed:
            objs[gid].placement = placement

    def refresh(self, present: Mapping[int, bool], holder: Mapping[int, int]) -> None:
        """Switch pairs on and off for the scene state (vectorised rule).

        Pairs with a missing object are off; two objects only when one is held; an
        object and the table only when it is held; a held object and its own gripper
        never (the grasp itself); everything else on.

        Args:
            present: object id -> on the table or held.
            holder: object id -> index of the arm holding it (absent: not held).
        """
        m = len(self.object_order)
        is_present = np.zeros(m + 1, dtype=bool)
        held_by = np.full(m + 1, -1, dtype=int)
        is_present[-1] = True  # index -1: "no object in this slot"
        for k, oid in enumerate(self.object_order):
            is_present[k] = present.get(oid, False)
            held_by[k] = holder.get(oid, -1)
        a, b = self._pair_obj[:, 0], self._pair_obj[:, 1]
        is_a, is_b = a >= 0, b >= 0
        active = is_present[a] & is_present[b]
        both = is_a & is_b
        active &= ~both | (held_by[a] >= 0) | (held_by[b] >= 0)
        single = is_a ^ is_b
        h = held_by[np.where(is_a, a, b)]
        group = self._pair_other_group
        active &= ~(single & (group == 0)) | (h >= 0)
        active &= ~(single & (group == 1) & (h >= 0) & (h == self._pair_other_arm))
        for k in np.nonzero(active != self._active)[0]:
            if active[k]:
                self.geom_data.activateCollisionPair(int(k))
            else:
                self.geom_data.deactivateCollisionPair(int(k))
        self._active = active

    # -- queries ------------------------------------------------------------------------------
    def collides(self) -> bool:
        """Broad phase + Coal narrow phase at the joint placements already in scene.data."""
        pin.updateGeometryPlacements(
            self.scene.model, self.scene.data, self.geom_model, self.geom_data
        )
        self.broadphase.update(False)
        return bool(self.broadphase.collide(self.callback))


def to_coal(m: pin.SE3) -> coal.Transform3s:
    """A Pinocchio placement as a Coal transform."""
    return coal.Transform3s(m.rotation, m.translation)
