"""Grasp-room constraints of a rearrangement: which objects the fingers need gone.

The geometry (grasp set, the 2F-85 open to its pre-grasp opening and closed on the
object, Coal) is :mod:`sdar_description.grasp_room`; this module asks it about
task-planner objects, caches the answers by pose, and turns them into the constraints
SDAR-T plans with:

- *pick room*: an object none of whose grasps at its current pose is free of the
  objects now on the table waits for the blockers of its least-blocked grasp;
- *goal room*: an object keeps at least one goal grasp free of the objects already
  at their goals ("some grasp free"). An object placed at its goal must not take the
  last free goal grasp of an unfinished object (it waits for that object), and an
  object at its goal that already blocks every goal grasp of an unfinished one must
  make room (leave for a buffer) and cannot return before that object is placed.

:func:`check_grasp_room` rejects, before planning, the instances no order can solve:
objects that box each other in at their start poses, or at their goals.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
from sdar_description.cell import Cell
from sdar_description.grasp_room import (
    GRASP_CLEARANCE,
    GraspDirection,
    grasp_directions,
    grasp_openings,
    gripper_hits,
    gripper_shape,
)

from .arrangement import ObjectSpec, Pose2
from .feasibility import InfeasibleError


class GraspRoom:
    """Cached grasp-room queries for one cell (any objects).

    Args:
        cell: the cell (gripper geometry, ``tabletop.max_grasp_width``).
        wrist: include ``wrist_3_link`` with the gripper (it rides rigidly on tool0).
        clearance: [m] a grasp closer than this to a neighbour is blocked (default: the
            motion planner's collision margin).
    """

    def __init__(
        self, cell: Cell, *, wrist: bool = True, clearance: float = GRASP_CLEARANCE
    ) -> None:
        self.cell = cell
        self.wrist = wrist
        self.clearance = clearance
        self._grasps: dict[ObjectSpec, tuple[GraspDirection, ...]] = {}
        self._pairs: dict[tuple[int | float, ...], int] = {}
        self._reach: dict[ObjectSpec, float] = {}
        self._reach_of: dict[int, tuple[ObjectSpec, float]] = {}
        self._specs: dict[int, ObjectSpec] = {}
        self._orders: dict[tuple, dict[int, frozenset[int]]] = {}

    def grasps(self, spec: ObjectSpec) -> tuple[GraspDirection, ...]:
        """The grasp set of an object (top-down)."""
        hit = self._grasps.get(spec)
        if hit is None:
            hit = grasp_directions(
                spec.shape.value, spec.size, max_width=self.cell.tabletop.max_grasp_width
            )
            self._grasps[spec] = hit
        return hit

    def reach(self, spec: ObjectSpec) -> float:
        """Radius [m] around the object's centre outside which no neighbour can block a grasp."""
        known = self._reach_of.get(spec.id)
        if known is not None and known[0] is spec:  # the caller's object again: no hashing
            return known[1]
        hit = self._reach.get(spec)
        if hit is None:
            off = self.cell.gripper.tcp_offset
            hit = max(
                (
                    gripper_shape(self.cell, opening, wrist=self.wrist)
                    for d in self.grasps(spec)
                    for opening in grasp_openings(self.cell, d.width)
                ),
                key=lambda s: s.reach_xy,
                default=None,
            )
            hit = (hit.reach_xy if hit else 0.0) + math.hypot(off[0], off[1]) + self.clearance
            self._reach[spec] = hit
        self._reach_of[spec.id] = (spec, hit)
        return hit

    def blocked(
        self,
        spec: ObjectSpec,
        pose: Pose2,
        other: ObjectSpec,
        other_pose: Pose2,
        *,
        close: bool = False,
    ) -> int:
        """Bit mask over ``grasps(spec)``: bit g set when ``other`` blocks grasp g.

        ``close``: the caller has already found the two within reach (:meth:`near`).
        Answers are cached by the exact poses (a planner reuses its pose objects).
        """
        if not close and math.hypot(other_pose.x - pose.x, other_pose.y - pose.y) > (
            self.reach(spec) + other.radius_xy
        ):
            return 0
        key = (
            spec.id,
            pose.x,
            pose.y,
            pose.theta,
            other.id,
            other_pose.x,
            other_pose.y,
            other_pose.theta,
        )
        hit = self._pairs.get(key)
        if hit is not None and self._specs.get(key[0]) is spec and self._specs.get(key[4]) is other:
            return hit
        if self._specs.get(spec.id) is not spec or self._specs.get(other.id) is not other:
            # Another object set (same ids, other sizes): forget the old answers.
            if any(self._specs.get(s.id, s) != s for s in (spec, other)):
                self._pairs.clear()
            self._specs[spec.id], self._specs[other.id] = spec, other
            hit = self._pairs.get(key)
        if hit is None:
            hit = 0
            at = (pose.x, pose.y, pose.theta)
            other_at = (other_pose.x, other_pose.y, other_pose.theta)
            for g, d in enumerate(self.grasps(spec)):
                if gripper_hits(
                    self.cell,
                    size=spec.size,
                    pose=at,
                    direction=d,
                    other_shape=other.shape.value,
                    other_size=other.size,
                    other_pose=other_at,
                    wrist=self.wrist,
                    clearance=self.clearance,
                ):
                    hit |= 1 << g
            self._pairs[key] = hit
        return hit

    def near(
        self,
        objects: Mapping[int, ObjectSpec],
        poses: Mapping[int, Pose2],
        others: Mapping[int, Pose2],
    ) -> dict[int, list[int]]:
        """For each id of ``poses``: the ids of ``others`` close enough to block a grasp."""
        a, b = sorted(poses), sorted(others)
        if not a or not b:
            return {i: [] for i in a}
        pa = np.array([[poses[i].x, poses[i].y] for i in a])
        pb = np.array([[others[j].x, others[j].y] for j in b])
        reach = np.array([self.reach(objects[i]) for i in a])
        rb = np.array([objects[j].radius_xy for j in b])
        d = np.hypot(pa[:, None, 0] - pb[None, :, 0], pa[:, None, 1] - pb[None, :, 1])
        close = d <= reach[:, None] + rb[None, :]
        return {i: [b[k] for k in np.flatnonzero(close[n]) if b[k] != i] for n, i in enumerate(a)}

    def blockers(
        self,
        objects: Mapping[int, ObjectSpec],
        oid: int,
        pose: Pose2,
        others: Mapping[int, Pose2],
        *,
        near: Iterable[int] | None = None,
    ) -> list[frozenset[int]]:
        """Per grasp of ``oid`` at ``pose``: the ids among ``others`` that block it.

        ``near``: the only ids of ``others`` worth testing (from :meth:`near`).
        """
        spec = objects[oid]
        out: list[set[int]] = [set() for _ in self.grasps(spec)]
        for j in others if near is None else near:
            q = others[j]
            if j == oid:
                continue
            mask = self.blocked(spec, pose, objects[j], q, close=near is not None)
            g = 0
            while mask:
                if mask & 1:
                    out[g].add(j)
                mask >>= 1
                g += 1
        return [frozenset(s) for s in out]


def least_blocked(blockers: list[frozenset[int]]) -> frozenset[int] | None:
    """The blockers of the grasp with fewest (ties: lowest ids); None when no grasp exists."""
    if not blockers:
        return None
    return min(blockers, key=lambda s: (len(s), sorted(s)))


@dataclass(frozen=True, slots=True)
class GraspAnalysis:
    """The grasp-room constraints of one step.

    Attributes:
        pick_blocked: unfinished object on the table with no free grasp → the blockers
            of its least-blocked grasp (they must move first).
        goal_boxed: unfinished object whose every goal grasp is blocked by objects at
            their goals → those objects (of the least-blocked grasp): they make room.
        boxes_in: unfinished object → the unfinished objects whose last free goal grasp
            it would take if placed at its goal now (it waits for them).
        boxes_in_pick: unfinished object → the objects not yet picked whose last free
            grasp where they lie it would take at its goal (it waits for them to be lifted,
            which may happen in the same step).
        make_room: objects at their goal that must leave for a buffer (they box in
            ``goal_boxed`` or ``pick_blocked`` objects).
        goal_blockers: unfinished object → per goal grasp, the ids on the table now
            (other than itself) that block it.
        pick_blockers: unfinished object on the table → per grasp, the ids on the table
            now that block it where it lies. A move straight to the goal keeps its grasp
            (the fingers hold the object where they closed), so it needs one grasp free
            at both ends.
        relay: unfinished object that has a free grasp where it lies and a free goal
            grasp, but no grasp free at both → the unfinished blockers of the grasp
            fewest stand in (it waits for them); empty when objects already at their
            goals block every such grasp (it can only reach its goal through a buffer).
    """

    pick_blocked: Mapping[int, frozenset[int]] = field(default_factory=dict)
    goal_boxed: Mapping[int, frozenset[int]] = field(default_factory=dict)
    boxes_in: Mapping[int, frozenset[int]] = field(default_factory=dict)
    boxes_in_pick: Mapping[int, frozenset[int]] = field(default_factory=dict)
    make_room: frozenset[int] = frozenset()
    goal_blockers: Mapping[int, list[frozenset[int]]] = field(default_factory=dict)
    pick_blockers: Mapping[int, list[frozenset[int]]] = field(default_factory=dict)
    relay: Mapping[int, frozenset[int]] = field(default_factory=dict)

    def edges(self) -> dict[int, set[int]]:
        """Grasp-room dependency edges ``i → j`` (i waits for j), by object."""
        out: dict[int, set[int]] = {}
        for i, js in self.pick_blocked.items():
            out.setdefault(i, set()).update(js)
        for i, ks in self.goal_boxed.items():
            out.setdefault(i, set()).update(ks)
        for j, iis in (*self.boxes_in.items(), *self.boxes_in_pick.items()):
            out.setdefault(j, set()).update(iis)
        for i, js in self.relay.items():
            if js:
                out.setdefault(i, set()).update(js)
        return out

    def can_pick(self, oid: int) -> bool:
        """True when some grasp of ``oid`` at its current pose is free."""
        return oid not in self.pick_blocked

    def can_place(self, oid: int, *, lifted: Iterable[int] = ()) -> bool:
        """True when ``oid`` may be placed at its goal now.

        Some goal grasp is free of the objects on the table other than ``lifted``
        (lifted in the same step) and, for an object still on the table, free where it
        lies too (the objects lifted with it are still there when the fingers close);
        and placing it boxes in no unfinished object.
        """
        gone = set(lifted) | {oid}
        if self.boxes_in.get(oid) or self.boxes_in_pick.get(oid, frozenset()) - gone:
            return False
        grasps = self.goal_blockers.get(oid)
        if grasps is None:
            return True
        pick = self.pick_blockers.get(oid)
        return any(not (b - gone) and (pick is None or not pick[g]) for g, b in enumerate(grasps))


def analyse(
    room: GraspRoom,
    objects: Mapping[int, ObjectSpec],
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    *,
    done: Iterable[int],
    held: Iterable[int] = (),
) -> GraspAnalysis:
    """The grasp-room constraints for ``current → goal``.

    Args:
        room: the cached geometry.
        objects: id → object; current/goal: id → pose (an object held by an arm keeps
            its pick pose in ``current``).
        done: ids at their goals; held: ids held by an arm (off the table).
    """
    done_set, held_set = set(done), set(held)
    table = {j: p for j, p in current.items() if j not in held_set}
    at_goal = {k: goal[k] for k in done_set if k not in held_set}
    unfinished = [i for i in sorted(goal) if i not in done_set]
    pick_blocked: dict[int, frozenset[int]] = {}
    goal_boxed: dict[int, frozenset[int]] = {}
    boxes_in: dict[int, set[int]] = {}
    boxes_in_pick: dict[int, set[int]] = {}
    goal_blockers: dict[int, list[frozenset[int]]] = {}
    make_room: set[int] = set()
    per_done: dict[int, list[frozenset[int]]] = {}
    lying = {i: current[i] for i in unfinished if i not in held_set}
    placed = {i: goal[i] for i in unfinished}
    # One distance matrix over every current and goal pose answers every "who is near".
    ids = sorted(goal)
    pts = [(i, current[i]) for i in ids if i not in held_set] + [(i, goal[i]) for i in ids]
    xy = np.array([[p.x, p.y] for _, p in pts])
    reach = np.array([room.reach(objects[i]) for i, _ in pts])
    rad = np.array([objects[i].radius_xy for i, _ in pts])
    dist = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    close_m = dist <= reach[:, None] + rad[None, :]
    row = {("c", i): k for k, (i, _) in enumerate(pts[: len(pts) - len(ids)])}
    row |= {("g", i): len(pts) - len(ids) + k for k, i in enumerate(ids)}

    n_cur = len(pts) - len(ids)
    owner = [i for i, _ in pts]

    def near_all(
        kind: str, sources: Iterable[int], target: str, among: Mapping[int, Pose2]
    ) -> dict[int, list[int]]:
        """Map each source id to the ids of ``among`` (at ``target`` poses) within reach."""
        srcs = list(sources)
        cols = [
            k
            for k in (range(n_cur) if target == "c" else range(n_cur, len(pts)))
            if owner[k] in among
        ]
        out: dict[int, list[int]] = {i: [] for i in srcs}
        if not srcs or not cols:
            return out
        sub = close_m[np.ix_([row[(kind, i)] for i in srcs], cols)]
        for a, b in zip(*np.nonzero(sub), strict=True):
            i, j = srcs[a], owner[cols[b]]
            if i != j:
                out[i].append(j)
        return out

    near_here = near_all("c", lying, "c", table)
    near_goal = near_all("g", placed, "c", table)
    near_done = near_all("g", placed, "g", at_goal)
    here: dict[int, list[frozenset[int]]] = {}
    for i in unfinished:
        if i in lying:
            here[i] = per = room.blockers(objects, i, current[i], table, near=near_here[i])
            if per and all(per):
                best = least_blocked(per)
                assert best is not None
                pick_blocked[i] = best
                make_room |= best & done_set
        goal_blockers[i] = room.blockers(objects, i, goal[i], table, near=near_goal[i])
        per_done[i] = room.blockers(objects, i, goal[i], at_goal, near=near_done[i])
        if per_done[i] and all(per_done[i]):
            best = least_blocked(per_done[i])
            assert best is not None
            goal_boxed[i] = best
            make_room |= best
    # Who would take i's last free grasp — at its goal (free of the objects staying at
    # their goals) or, while it still waits to be picked, at its current pose?
    movers = {j: goal[j] for j in [*unfinished, *make_room]}
    moving_in = {j: q for j, q in movers.items() if current[j] != q}
    near_cg = near_all("c", lying, "g", moving_in)
    near_gg = near_all("g", placed, "g", movers)
    for i in unfinished:
        if i in lying:
            free = [g for g, b in enumerate(here[i]) if not (b - make_room)]
            for j in near_cg[i]:
                mask = room.blocked(objects[i], current[i], objects[j], goal[j], close=True)
                if mask and all(mask >> g & 1 for g in free):
                    boxes_in_pick.setdefault(j, set()).add(i)
        free = [g for g, b in enumerate(per_done[i]) if not (b - make_room)]
        for j in near_gg[i]:
            mask = room.blocked(objects[i], goal[i], objects[j], goal[j], close=True)
            if mask and all(mask >> g & 1 for g in free):
                boxes_in.setdefault(j, set()).add(i)
    # The goal order: j waits for i when j at its goal blocks the grasp i keeps for its
    # placing (see goal_order).
    unfinished_set = set(unfinished)
    for i, later in goal_order(room, objects, goal).items():
        if i not in unfinished_set:
            continue
        for j in later & unfinished_set:
            if j != i and j not in make_room:
                boxes_in.setdefault(j, set()).add(i)
    # A grasp free where the object lies and a grasp free at its goal may not be the same
    # one: the object then waits for the unfinished objects in the way of the grasp
    # fewest block at both ends (objects at their goals stay: it relays via a buffer).
    relay: dict[int, frozenset[int]] = {}
    for i in unfinished:
        per, goal_per = here.get(i), goal_blockers[i]
        if (
            not per
            or i in pick_blocked
            or all(goal_per)
            or any(not (a or b) for a, b in zip(per, goal_per, strict=True))
        ):
            continue
        both = [(a | b) - {i} for a, b in zip(per, goal_per, strict=True)]
        waits = [b for b in both if not (b & done_set)]
        relay[i] = least_blocked(waits) if waits else frozenset()
    return GraspAnalysis(
        pick_blocked=pick_blocked,
        goal_boxed=goal_boxed,
        boxes_in={j: frozenset(v) for j, v in boxes_in.items()},
        boxes_in_pick={j: frozenset(v) for j, v in boxes_in_pick.items()},
        make_room=frozenset(make_room),
        goal_blockers=goal_blockers,
        pick_blockers=here,
        relay=relay,
    )


def _peel(
    room: GraspRoom,
    objects: Mapping[int, ObjectSpec],
    poses: Mapping[int, Pose2],
    *,
    after: dict[int, frozenset[int]] | None = None,
) -> tuple[list[int], dict[int, frozenset[int]]]:
    """Repeatedly remove an object with a free grasp; returns (removal order, stuck → blockers).

    ``after`` (filled when given): for each removed object, the blockers, among all of
    ``poses``, of the free grasp it was removed with that has the fewest (all removed
    before it).
    """
    remaining = dict(poses)
    order: list[int] = []
    progress = True
    near = room.near(objects, poses, poses)
    while remaining and progress:
        progress = False
        for i in sorted(remaining):
            close = [j for j in near[i] if j in remaining]
            per = room.blockers(objects, i, remaining[i], remaining, near=close)
            if per and not all(per):
                if after is not None:
                    full = room.blockers(objects, i, poses[i], poses, near=near[i])
                    after[i] = min(
                        (full[g] for g, b in enumerate(per) if not b),
                        key=lambda s: (len(s), sorted(s)),
                    )
                order.append(i)
                del remaining[i]
                progress = True
    stuck = {}
    for i in sorted(remaining):
        best = least_blocked(room.blockers(objects, i, remaining[i], remaining))
        stuck[i] = best if best is not None else frozenset()
    return order, stuck


def goal_order(
    room: GraspRoom, objects: Mapping[int, ObjectSpec], goal: Mapping[int, Pose2]
) -> dict[int, frozenset[int]]:
    """A placing order that keeps a goal grasp free for every object: i → objects placed after i.

    Placing in the reverse of a peel of the goal arrangement leaves each object, when
    it is placed, the grasp it was peeled with: the objects that block that grasp at
    their goals come after it. Those precedences are acyclic by construction; the
    task planner adds them to the dependency graph so that it never places an object
    that takes the last goal grasp of one it cannot place first (two such objects wait
    for each other forever otherwise). Objects the peel cannot remove get no entry
    (:func:`check_grasp_room` refuses such goals).
    """
    key = tuple((i, p.x, p.y, p.theta, objects[i]) for i, p in sorted(goal.items()))
    hit = room._orders.get(key)
    if hit is None:
        after: dict[int, frozenset[int]] = {}
        _peel(room, objects, goal, after=after)
        hit = room._orders[key] = after
    return hit


def _describe(stuck: Mapping[int, frozenset[int]], objects: Mapping[int, ObjectSpec]) -> str:
    parts = []
    for i, b in stuck.items():
        if not b:
            parts.append(f"{i} (no side of {objects[i].shape.value} {i} fits the gripper)")
        else:
            parts.append(f"{i} (every grasp hits {', '.join(map(str, sorted(b)))})")
    return "; ".join(parts)


def check_grasp_room(
    room: GraspRoom,
    objects: Mapping[int, ObjectSpec],
    start: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
) -> None:
    """Raise :class:`InfeasibleError` when no order of moves can grasp every object.

    Start: the objects that remain after repeatedly picking one with a free grasp can
    never be picked. Goal: placing in the reverse of such a peel of the goal
    arrangement is the only way to keep a grasp free for each object; what remains
    boxes itself in. Objects with no grasp at all (no side fits) fail both.
    """
    for name, poses in (("start", start), ("goal", goal)):
        _, stuck = _peel(room, objects, poses)
        if stuck:
            raise InfeasibleError(
                f"objects {sorted(stuck)} are boxed in at their {name} poses: the gripper "
                f"(open to grasp or closed on the object) collides with a neighbour in every "
                f"grasp, whatever the order — "
                f"{_describe(stuck, objects)}"
            )


def buffer_keeps_room(
    room: GraspRoom,
    objects: Mapping[int, ObjectSpec],
    oid: int,
    pose: Pose2,
    *,
    table: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    done: Iterable[int],
) -> bool:
    """True when ``oid`` put down at ``pose`` (a buffer) leaves every grasp room intact.

    It keeps a free grasp there itself, takes no object's last free grasp on the table
    (``table``: the other objects' poses after the step), and takes no unfinished
    object's last goal grasp free of ``table``.
    """
    if not room.grasps(objects[oid]):
        return False
    per = room.blockers(objects, oid, pose, table)
    if all(per):
        return False
    done_set = set(done)
    spec = objects[oid]
    for i, p in table.items():
        if i == oid:
            continue
        places = [p] if i in done_set else [p, goal[i]]
        for q in places:
            if math.hypot(q.x - pose.x, q.y - pose.y) > room.reach(objects[i]) + spec.radius_xy:
                continue
            mask = room.blocked(objects[i], q, spec, pose)
            if not mask:
                continue
            others = {j: r for j, r in table.items() if j != i}
            free = [g for g, b in enumerate(room.blockers(objects, i, q, others)) if not b]
            if free and all(mask >> g & 1 for g in free):
                return False
    return True


def buffer_interference(
    room: GraspRoom,
    objects: Mapping[int, ObjectSpec],
    oid: int,
    pose: Pose2,
    *,
    table: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    done: Iterable[int],
) -> int:
    """How many grasp sets ``oid`` put down at ``pose`` reaches into.

    Counts the objects of ``table`` whose grasps where they lie, and the unfinished ones
    whose grasps at their goals, it blocks at least one of. 0 is what the order search
    (:mod:`.order_model`) assumes of a buffer: free space, in nobody's way.
    """
    spec = objects[oid]
    done_set = set(done)
    count = 0
    for i, p in table.items():
        if i == oid:
            continue
        for q in [p] if i in done_set else [p, goal[i]]:
            if math.hypot(q.x - pose.x, q.y - pose.y) > room.reach(objects[i]) + spec.radius_xy:
                continue
            if room.blocked(objects[i], q, spec, pose):
                count += 1
    return count
