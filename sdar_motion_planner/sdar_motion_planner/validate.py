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
from sdar_task_planner.coordination import blocking_indices
from sdar_task_planner.feasibility import InfeasibleError, check_arrangement
from sdar_task_planner.plan_format import ASYNC_MODE

from .collision import CollisionScene, object_transform
from .path_planning import TRAJECTORY_CHECK_RESOLUTION, densify

ARMS = ("left", "right")
# Joint speed [rad/s] under which an arm counts as at rest for its gripper (the driver
# shim's limit for actuating a gripper).
REST_SPEED = 0.01


@dataclass(frozen=True, slots=True)
class ValidationOptions:
    """Tolerances of the checker.

    Attributes:
        resolution: joint step [rad] between collision-checked states.
        position_tol, angle_tol: object pose tolerance [m], [rad] at goals and placements.
        limit_tol: relative slack on velocity and acceleration limits.
        continuity_tol: largest joint jump [rad] between steps.
        explain: name the colliding pairs in a collision's message (a second sweep over
            every pair; the asynchronous scheduler, which only needs the verdict of its
            many trials, turns it off).
    """

    resolution: float = TRAJECTORY_CHECK_RESOLUTION
    position_tol: float = 0.002
    angle_tol: float = math.radians(1.0)
    limit_tol: float = 1e-3
    continuity_tol: float = 1e-4
    explain: bool = True


class PlanViolation(Exception):  # noqa: N818 - a violation, as users say it
    """The first thing wrong with a plan.

    Attributes:
        t: for a collision, the time [s] on the checked timeline of its first sample
            (None otherwise).
        q: the joint positions (12,) [rad] there.
    """

    def __init__(
        self, where: str, what: str, *, t: float | None = None, q: np.ndarray | None = None
    ) -> None:
        super().__init__(f"{where}: {what}")
        self.t, self.q = t, q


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
        start = TableState(dict(current), {}, dict(openings))
        queues: dict[str, list[Mapping[str, Any]]] = {arm: [] for arm in ARMS}
        for m in step.get("moves", []):
            if m.get("arm") not in queues or int(m["object"]) not in objects:
                raise PlanViolation(where, f"move of an unknown arm or object: {dict(m)}")
            queues[m["arm"]].append(m)
        events = sorted(step.get("gripper_events", []), key=lambda e: e["t"])
        if step.get("mode") == ASYNC_MODE:
            _check_rest_at_events(t, qd, events, where)
        state = check_timeline(
            scene, instance, cell, t, q, events, start, where=where, options=o, moves=queues
        )
        if state.held:
            held_ids = sorted(oid for oid, _ in state.held.values())
            raise PlanViolation(where, f"step ends with objects still held: {held_ids}")
        left = {arm: [int(m["object"]) for m in ms] for arm, ms in queues.items() if ms}
        if left:
            raise PlanViolation(
                where, f"moves never carried out (no release at their target): {left}"
            )
        if step.get("mode") == ASYNC_MODE:
            check_delays(scene, instance, cell, t, q, qd, events, start, where=where, options=o)
            drift = float(plan.get("timelines", {}).get("drift_tolerance_s", 0.0))
            for arm in ARMS if drift > 0 else ():
                ts, qs, shifted_events = shifted(t, q, events, arm, drift)
                check_timeline(
                    scene, instance, cell, ts, qs, shifted_events, start,
                    where=f"{where}, the {arm} arm {drift} s late", options=o,
                )  # fmt: skip
        current, openings = state.on_table, state.openings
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


@dataclass(slots=True)
class TableState:
    """Where the objects are at one instant of a plan.

    Attributes:
        on_table: id → pose of every object standing on the table.
        held: arm → (object id, (4, 4) pose of the object in the TCP frame).
        openings: arm → finger opening [m] of its last gripper event.
    """

    on_table: dict[int, Pose2]
    held: dict[str, tuple[int, np.ndarray]]
    openings: dict[str, float]

    def copy(self) -> TableState:
        """An independent copy."""
        return TableState(dict(self.on_table), dict(self.held), dict(self.openings))


def check_timeline(
    scene: CollisionScene,
    instance: Instance,
    cell: Cell,
    t: np.ndarray,
    q: np.ndarray,
    events: list[Mapping[str, Any]],
    state: TableState,
    *,
    where: str,
    options: ValidationOptions,
    moves: dict[str, list[Mapping[str, Any]]] | None = None,
    collisions: bool = True,
) -> TableState:
    """Check both arms along ``q`` (N, 12) at times ``t`` with ``events`` (sorted by time).

    Between events: collisions at the checker's joint resolution, held objects attached
    (skipped with ``collisions=False``, which only follows the events). At a ``close``:
    the object stands on the table and the TCP lies inside it; at an ``open`` of a held
    object: the object lands flat on the table, apart from every other object. With
    ``moves`` (arm → its moves in order, consumed here), each grasp is of the arm's next
    move's object where the move starts, each release at its target.

    Returns:
        The state after the last event.

    Raises:
        PlanViolation: the first problem, with its time.
    """
    o = options
    objects = instance.objects
    on_table, held, openings = dict(state.on_table), dict(state.held), dict(state.openings)
    segment_start = 0
    for event in [*events, None]:
        end = len(t) - 1 if event is None else int(np.searchsorted(t, event["t"] - 1e-9))
        end = min(max(end, 0), len(t) - 1)
        if collisions:
            set_scene(scene, on_table, held, openings)
            _check_segment(
                scene, q[segment_start : end + 1], t[segment_start : end + 1], o.resolution, where,
                explain=o.explain,
            )  # fmt: skip
        segment_start = end
        if event is None:
            break
        arm, oid = event["arm"], int(event["object"])
        tcp = scene.tcp_pose(q[end], arm)
        at = f"{where}, t={event['t']:.3f} s"
        queue = None if moves is None else moves.get(arm, [])
        if event["action"] == "close":
            if arm in held:
                raise PlanViolation(at, f"{arm} gripper closes while holding object {held[arm][0]}")
            if oid not in on_table:
                holder = [a for a, (h, _) in held.items() if h == oid]
                why = f"held by the {holder[0]} arm" if holder else "unknown"
                raise PlanViolation(at, f"{arm} gripper closes on object {oid}, which is {why}")
            if queue is not None:
                if not queue or int(queue[0]["object"]) != oid:
                    nxt = int(queue[0]["object"]) if queue else None
                    raise PlanViolation(
                        at, f"{arm} gripper closes on object {oid}; its next move is of {nxt}"
                    )
                if not on_table[oid].close_to(
                    Pose2(*queue[0]["from"]), position_tol=o.position_tol, angle_tol=o.angle_tol
                ):
                    raise PlanViolation(at, f"object {oid} is not where the move starts")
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
            openings[arm] = float(event.get("opening", spec.grasp_width))
        elif event["action"] == "open" and arm not in held:
            openings[arm] = float(event.get("opening", cell.gripper.max_opening))
        elif event["action"] == "open":
            if held[arm][0] != oid:
                raise PlanViolation(at, f"{arm} gripper opens but does not hold object {oid}")
            obj = tcp @ held.pop(arm)[1]
            spec = objects[oid]
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, obj[2, 2]))))
            lift = obj[2, 3] - 0.5 * spec.height
            if abs(lift) > 0.005 or tilt > 2.0:
                raise PlanViolation(
                    at, f"object {oid} released {lift:+.3f} m off the table or tilted {tilt:.1f}°"
                )
            pose = _pose_from_transform(obj)
            if queue is not None:
                target = Pose2(*queue[0]["to"]) if queue else None
                if target is None or not pose.close_to(
                    target, position_tol=o.position_tol, angle_tol=o.angle_tol
                ):
                    raise PlanViolation(
                        at, f"object {oid} lands at {pose.as_list()}, not at the move's target"
                    )
                queue.pop(0)
            on_table[oid] = pose
            try:  # nothing is put down on a spot another object still occupies
                check_arrangement(objects, on_table, cell.tabletop, name=f"object {oid} released")
            except InfeasibleError as err:
                raise PlanViolation(at, str(err)) from None
            openings[arm] = float(event.get("opening", cell.gripper.max_opening))
        else:
            raise PlanViolation(at, f"unknown gripper action {event['action']!r}")
    return TableState(on_table, held, openings)


def _check_rest_at_events(
    t: np.ndarray, qd: np.ndarray, events: list[Mapping[str, Any]], where: str
) -> None:
    """In an asynchronous block each gripper acts with its own arm at rest."""
    for e in events:
        k = ARMS.index(e["arm"])
        v = np.array([np.interp(e["t"], t, qd[:, j]) for j in range(6 * k, 6 * k + 6)])
        if np.abs(v).max() > REST_SPEED:
            raise PlanViolation(
                f"{where}, t={e['t']:.3f} s",
                f"{e['arm']} gripper acts while its arm moves at {np.abs(v).max():.3f} rad/s",
            )


def arm_moving(qd: np.ndarray, arm: str) -> np.ndarray:
    """(N,) True where ``arm`` moves (faster than :data:`REST_SPEED`)."""
    k = ARMS.index(arm)
    return np.abs(qd[:, 6 * k : 6 * k + 6]).max(axis=1) > REST_SPEED


def wait_points(
    t: np.ndarray, qd: np.ndarray, events: list[Mapping[str, Any]], arm: str
) -> list[float]:
    """Where ``arm`` may wait for the other arm: its first motion, and after each gripper event.

    These are the coordination points of an asynchronous block: the driver shim starts
    an arm's motion at one only once every blocking event (:func:`blocking_events`) of
    the other arm up to that plan time is confirmed.
    """
    moving = arm_moving(qd, arm)
    out = []
    for start in [t[0], *(float(e["t"]) for e in events if e["arm"] == arm)]:
        k = int(np.searchsorted(t, start - 1e-9))
        later = np.flatnonzero(moving[k:])
        if len(later):
            out.append(float(t[max(k + int(later[0]) - 1, k)]))
    return sorted(set(out))


def blocking_events(events: list[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The events the other arm waits for, in time order (:mod:`sdar_task_planner.coordination`)."""
    arms, actions = [e["arm"] for e in events], [e["action"] for e in events]
    index = blocking_indices(arms, actions, [e["t"] for e in events])
    return [events[k] for k in sorted(index, key=lambda k: (events[k]["t"], k))]


def shifted(
    t: np.ndarray, q: np.ndarray, events: list[Mapping[str, Any]], arm: str, delay: float
) -> tuple[np.ndarray, np.ndarray, list[Mapping[str, Any]]]:
    """The timeline with ``arm`` ``delay`` [s] behind the other (it holds its start meanwhile).

    The timeline gets ``delay`` longer (the other arm holds its end). What the driver
    shim's relative-timing tolerance allows while both arms move.
    """
    dt = float(np.median(np.diff(t))) if len(t) > 1 else delay
    n = max(1, round(delay / dt))
    k = 6 * ARMS.index(arm)
    out = np.concatenate([q, np.repeat(q[-1:], n, axis=0)])
    out[:, k : k + 6] = np.concatenate([np.repeat(q[:1, k : k + 6], n, axis=0), q[:, k : k + 6]])
    ts = np.concatenate([t, t[-1] + dt * np.arange(1, n + 1)])
    late = [{**e, "t": e["t"] + n * dt} if e["arm"] == arm else e for e in events]
    return ts, out, sorted(late, key=lambda e: e["t"])


def check_delays(
    scene: CollisionScene,
    instance: Instance,
    cell: Cell,
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    events: list[Mapping[str, Any]],
    start: TableState,
    *,
    where: str,
    options: ValidationOptions,
    after: float = -math.inf,
) -> None:
    """An asynchronous block stays collision-free when a gripper is late.

    When arm X's gripper acting at ``a`` (a blocking event) takes longer than planned,
    X stands at its pose of ``a`` while the other arm Y goes on to its first wait point
    ``N`` at or after ``a`` (the shim's coordination: Y starts a motion only once X's
    blocking events up to it are confirmed); then Y stands at its pose of ``N`` while X
    catches up. Both are checked for every blocking event during which Y moves (and
    whose N is at or after ``after`` [s]): (a) Y along its plan over [a, N] against X
    frozen, (b) X along its plan over [a, N] against Y frozen at N, with Y's gripper
    events up to N done.

    Raises:
        PlanViolation: naming the event and the case.
    """
    blocking = blocking_events(events)
    for x in ARMS:
        y = ARMS[1 - ARMS.index(x)]
        ky, kx = 6 * ARMS.index(y), 6 * ARMS.index(x)
        waits_y = wait_points(t, qd, events, y)
        moving_y = arm_moving(qd, y)
        for a in sorted({float(e["t"]) for e in blocking if e["arm"] == x}):
            n = next((w for w in waits_y if w >= a - 1e-9), float(t[-1]))
            if n < after:
                continue
            i0 = int(np.searchsorted(t, a - 1e-9))
            i1 = int(np.searchsorted(t, n - 1e-9))
            if i1 <= i0 or not moving_y[i0 : i1 + 1].any():
                continue
            before = [e for e in events if e["t"] <= a + 1e-9]
            y_events = [e for e in events if e["arm"] == y and a + 1e-9 < e["t"] <= n + 1e-9]
            x_events = [e for e in events if e["arm"] == x and a + 1e-9 < e["t"] <= n + 1e-9]
            tw = t[i0 : i1 + 1]
            at = f"{where}, {x} gripper at t={a:.3f} s late"
            state = check_timeline(
                scene, instance, cell, t, q, before, start, where=at, options=options,
                collisions=False,
            )  # fmt: skip
            frozen_x = q[i0 : i1 + 1].copy()
            frozen_x[:, kx : kx + 6] = q[i0, kx : kx + 6]
            check_timeline(
                scene, instance, cell, tw, frozen_x, y_events, state,
                where=f"{at}, {y} arm going on", options=options,
            )  # fmt: skip
            ahead = check_timeline(
                scene, instance, cell, t, q, y_events, state, where=at, options=options,
                collisions=False,
            )  # fmt: skip
            frozen_y = q[i0 : i1 + 1].copy()
            frozen_y[:, ky : ky + 6] = q[i1, ky : ky + 6]
            check_timeline(
                scene, instance, cell, tw, frozen_y, x_events, ahead,
                where=f"{at}, {x} arm catching up", options=options,
            )  # fmt: skip


def set_scene(scene: CollisionScene, on_table, held, openings) -> None:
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
    scene: CollisionScene,
    q: np.ndarray,
    t: np.ndarray,
    resolution: float,
    where: str,
    *,
    explain: bool = True,
) -> None:
    if len(q) == 0:
        return
    dense = densify(q, resolution)
    hits = scene.in_collision_batch(dense)
    if hits.any():
        bad = dense[int(np.argmax(hits))]
        k = int(np.argmin(np.abs(q - bad).max(axis=1)))
        what = f"collision between {scene.colliding_pairs(bad)[:2]}" if explain else "collision"
        raise PlanViolation(f"{where}, t={t[k]:.3f} s", what, t=float(t[k]), q=bad)
