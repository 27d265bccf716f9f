"""``sdar validate``: replay a ``sdar-plan/1`` file and check it, independently of the planner.

Only the instance, the plan file and the cell are used. Objects follow the
grippers from the TCP pose at each ``close`` event to the pose at the matching
``open``; collisions are checked along every trajectory at a fine joint
resolution with held objects attached. The first violation is reported with
its step, time and reason.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from sdar_description.cell import Cell
from sdar_task_planner.arrangement import Instance, Pose2, wrap_angle
from sdar_task_planner.feasibility import InfeasibleError, check_arrangement

from .collision import CollisionScene, object_transform
from .path_planning import TRAJECTORY_CHECK_RESOLUTION, densify

ARMS = ("left", "right")


@dataclass(frozen=True, slots=True)
class ValidationOptions:
    """Tolerances of the checker.

    Attributes:
        resolution: joint step [rad] between collision-checked states.
        position_tol, angle_tol: object pose tolerance [m], [rad] at goals and placements.
        limit_tol: relative slack on velocity and acceleration limits.
        continuity_tol: largest joint jump [rad] between steps.
    """

    resolution: float = TRAJECTORY_CHECK_RESOLUTION
    position_tol: float = 0.002
    angle_tol: float = math.radians(1.0)
    limit_tol: float = 1e-3
    continuity_tol: float = 1e-4


class PlanViolation(Exception):  # noqa: N818 - a violation, as users say it
    """The first thing wrong with a plan."""

    def __init__(self, where: str, what: str) -> None:
        super().__init__(f"{where}: {what}")


def _pose_from_transform(t: np.ndarray) -> Pose2:
    return Pose2(float(t[0, 3]), float(t[1, 3]), math.atan2(t[1, 0], t[0, 0]))


def validate_plan(
    instance: Instance,
    plan: Mapping[str, Any],
    cell: Cell,
    options: ValidationOptions | None = None,
) -> None:
    """Raise :class:`PlanViolation` at the first problem; return quietly when the plan holds."""
    o = options or ValidationOptions()
    if plan.get("joint_names") != cell.joint_names():
        raise PlanViolation("plan", f"joint_names must be {cell.joint_names()}")
    if not plan.get("success"):
        raise PlanViolation("plan", f"the plan reports failure: {plan.get('message')}")
    objects = instance.objects
    current = dict(instance.start)
    scene = CollisionScene(cell, objects)
    lim = cell.limits
    qmin = np.concatenate([lim.position_min] * 2)
    qmax = np.concatenate([lim.position_max] * 2)
    vmax = np.concatenate([lim.velocity] * 2) * (1 + o.limit_tol)
    amax = np.concatenate([lim.acceleration] * 2) * (1 + o.limit_tol)
    openings = {arm: cell.gripper.max_opening for arm in ARMS}
    last_q = None
    for step in plan.get("steps", []):
        where = f"step {step.get('index')}"
        traj = step.get("trajectory")
        if not traj:
            raise PlanViolation(where, "no trajectory (a task-only plan cannot be validated)")
        t = np.asarray(traj["t"], dtype=float)
        q = np.asarray(traj["q"], dtype=float)
        qd = np.asarray(traj["qd"], dtype=float)
        qdd = np.asarray(traj.get("qdd", np.zeros_like(qd)), dtype=float)
        if q.ndim != 2 or q.shape[1] != 12 or len(t) != len(q) or qd.shape != q.shape:
            raise PlanViolation(where, f"trajectory arrays have inconsistent shapes {q.shape}")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.all(np.isfinite(t))):
            raise PlanViolation(where, "trajectory has non-finite values")
        if t[0] != 0.0 or np.any(np.diff(t) <= 0):
            bad = int(np.argmax(np.diff(t) <= 0)) if len(t) > 1 else 0
            raise PlanViolation(where, f"time must start at 0 and increase (sample {bad})")
        if last_q is not None and np.max(np.abs(q[0] - last_q)) > o.continuity_tol:
            raise PlanViolation(where, "trajectory does not start where the previous one ended")
        last_q = q[-1]
        for name, values, bound in (("velocity", qd, vmax), ("acceleration", qdd, amax)):
            over = np.abs(values) > bound
            if over.any():
                k, j = np.argwhere(over)[0]
                raise PlanViolation(
                    f"{where}, t={t[k]:.3f} s",
                    f"joint {cell.joint_names()[j]} {name} "
                    f"{values[k, j]:.3f} exceeds {bound[j]:.3f}",
                )
        if np.any(q < qmin - 1e-9) or np.any(q > qmax + 1e-9):
            k = int(np.argwhere((q < qmin) | (q > qmax))[0][0])
            raise PlanViolation(f"{where}, t={t[k]:.3f} s", "joint position outside its limits")
        jump = np.abs(np.diff(q, axis=0)) > vmax * np.diff(t)[:, None] * 1.05 + 1e-6
        if jump.any():
            k = int(np.argwhere(jump)[0][0])
            raise PlanViolation(
                f"{where}, t={t[k]:.3f} s",
                "positions jump faster than the velocity limit allows (discontinuous trajectory)",
            )
        moves = {m["arm"]: m for m in step.get("moves", [])}
        for m in moves.values():
            oid = int(m["object"])
            if oid not in current:
                raise PlanViolation(where, f"unknown object {oid}")
            if not current[oid].close_to(
                Pose2(*m["from"]), position_tol=o.position_tol, angle_tol=o.angle_tol
            ):
                raise PlanViolation(where, f"object {oid} is not where the move starts")
        events = sorted(step.get("gripper_events", []), key=lambda e: e["t"])
        held: dict[str, tuple[int, np.ndarray]] = {}
        on_table = dict(current)
        # Finger openings change only through gripper events (an "open" while holding
        # nothing pre-shapes the fingers to the grasp's opening).
        pre = openings
        segment_start = 0
        for event in [*events, None]:
            end = len(t) - 1 if event is None else int(np.searchsorted(t, event["t"] - 1e-9))
            _set_scene(scene, on_table, held, pre)
            _check_segment(
                scene, q[segment_start : end + 1], t[segment_start : end + 1], o.resolution, where
            )
            segment_start = end
            if event is None:
                break
            arm, oid = event["arm"], int(event["object"])
            k = min(max(end, 0), len(t) - 1)
            tcp = scene.tcp_pose(q[k], arm)
            at = f"{where}, t={event['t']:.3f} s"
            if event["action"] == "close":
                spec = objects[oid]
                obj = object_transform(spec, on_table[oid])
                local = np.linalg.inv(obj) @ tcp
                inside = (
                    abs(local[2, 3]) <= 0.5 * spec.height
                    and math.hypot(local[0, 3], local[1, 3]) <= 0.5 * spec.grasp_width
                )
                if not inside:
                    raise PlanViolation(
                        at, f"{arm} gripper closes at {tcp[:3, 3].round(3)}, not on object {oid}"
                    )
                held[arm] = (oid, np.linalg.inv(tcp) @ obj)
                on_table.pop(oid)
                pre[arm] = float(event.get("opening", spec.grasp_width))
            elif event["action"] == "open" and arm not in held:
                pre[arm] = float(event.get("opening", cell.gripper.max_opening))
            elif event["action"] == "open":
                if held[arm][0] != oid:
                    raise PlanViolation(at, f"{arm} gripper opens but does not hold object {oid}")
                obj = tcp @ held.pop(arm)[1]
                spec = objects[oid]
                tilt = math.degrees(math.acos(max(-1.0, min(1.0, obj[2, 2]))))
                lift = obj[2, 3] - 0.5 * spec.height
                if abs(lift) > 0.005 or tilt > 2.0:
                    raise PlanViolation(
                        at,
                        f"object {oid} released {lift:+.3f} m off the table or tilted {tilt:.1f}°",
                    )
                pose = _pose_from_transform(obj)
                target = Pose2(*moves[arm]["to"]) if arm in moves else None
                if target is None or not pose.close_to(
                    target, position_tol=o.position_tol, angle_tol=o.angle_tol
                ):
                    raise PlanViolation(
                        at, f"object {oid} lands at {pose.as_list()}, not at the move's target"
                    )
                on_table[oid] = pose
                pre[arm] = float(event.get("opening", cell.gripper.max_opening))
            else:
                raise PlanViolation(at, f"unknown gripper action {event['action']!r}")
        if held:
            raise PlanViolation(where, f"step ends with objects still held: {sorted(held)}")
        current = on_table
        try:
            check_arrangement(objects, current, cell.tabletop, name=f"after {where}")
        except InfeasibleError as err:
            raise PlanViolation(where, str(err)) from None
    for oid, pose in current.items():
        g = instance.goal[oid]
        if not pose.close_to(g, position_tol=o.position_tol, angle_tol=o.angle_tol):
            d = math.hypot(pose.x - g.x, pose.y - g.y)
            raise PlanViolation(
                "final arrangement",
                f"object {oid} is {d * 1000:.1f} mm / "
                f"{math.degrees(abs(wrap_angle(pose.theta - g.theta))):.1f}° "
                "from its goal",
            )


def _set_scene(scene: CollisionScene, on_table, held, openings) -> None:
    """Objects on the table, held ones attached; every gripper at its current opening.

    A closed gripper stands at the opening of its ``close`` event: the pads stop on the
    object across the grasp's own width, not across its narrowest side (R6-s1's box was
    held across 42 mm; at its 32 mm side the linkage reached the other gripper).
    """
    for arm in ARMS:
        scene.detach(arm)
    scene.set_object_poses(on_table)
    for arm in ARMS:
        scene.set_fingers(arm, openings[arm])
        if arm in held:
            oid, tcp_T_obj = held[arm]
            scene.attach(arm, oid, tcp_T_obj)


def _check_segment(
    scene: CollisionScene, q: np.ndarray, t: np.ndarray, resolution: float, where: str
) -> None:
    if len(q) == 0:
        return
    dense = densify(q, resolution)
    hits = scene.in_collision_batch(dense)
    if hits.any():
        bad = dense[int(np.argmax(hits))]
        k = int(np.argmin(np.abs(q - bad).max(axis=1)))
        pairs = scene.colliding_pairs(bad)
        raise PlanViolation(f"{where}, t={t[k]:.3f} s", f"collision between {pairs[:2]}")
