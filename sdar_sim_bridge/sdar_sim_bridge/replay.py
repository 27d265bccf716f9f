"""Replay a ``sdar-plan/1`` plan in the mesh simulation, headless and without ROS.

The proof that a plan holds on the real shapes: every step's trajectory drives the
arms' servos (positions and velocities interpolated at the physics rate, as the
UR driver's trajectory controller does), gripper events command Menagerie's 2F-85
at their times (a close ``squeeze`` narrower than the object, as the driver shim
does), objects are carried by friction alone, and every physics step's contacts are
sorted into the classes of :mod:`.contacts`:

- while a step runs, each arm's gripper may touch the object of its move (the
  one it picks, holds or has just let go of);
- an object is in hand from its arm's ``close`` event to the matching ``open``;
  it may touch the table only at its landing spots — where the move picks it up
  (``from``) and puts it down (``to``).

The result holds, per class, the contact episodes, the first time and the deepest
penetration, and every object's final error against the instance's goal.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from sdar_description.cell import Cell
from sdar_task_planner.arrangement import Instance, Shape, wrap_angle

from .contacts import ContactClass, ContactLog
from .scene import SimScene

# A close command drives the pads this far [m] inside the object's width, so they press
# (the driver shim's close_squeeze).
CLOSE_SQUEEZE = 0.01
# Time the arms hold the end of each step before the next starts [s].
STEP_SETTLE = 0.2
# Time everything settles after the last step before the final errors are taken [s].
FINAL_SETTLE = 0.5
# Floors of the proof: final error of every object [m], [rad].
POSITION_TOL = 0.005
ANGLE_TOL = 0.05


@dataclass(frozen=True, slots=True)
class ObjectError:
    """An object's final error against its goal: position [m], yaw [rad], tilt [rad].

    The yaw error of a cylinder is 0: its yaw does not change where it stands.
    """

    position: float
    angle: float
    tilt: float

    def to_dict(self) -> dict[str, float]:
        """JSON form in mm and rad."""
        return {
            "position_mm": round(1000.0 * self.position, 2),
            "angle_rad": round(self.angle, 4),
            "tilt_rad": round(self.tilt, 4),
        }


@dataclass
class ReplayResult:
    """What a replay saw.

    Attributes:
        contacts: per contact class, episodes, first time, deepest penetration.
        errors: object id → final error against the instance's goal.
        tracking_error: largest joint tracking error [rad] while moving.
        sim_time: simulated time [s]; wall_time: wall time of the replay [s].
        grasp_slip: per close/open pair, the held object's drift relative to the TCP
            between the end of the close dwell and the open [m].
    """

    contacts: ContactLog
    errors: dict[int, ObjectError]
    tracking_error: float
    sim_time: float
    wall_time: float
    grasp_slip: list[float] = field(default_factory=list)

    @property
    def contact_count(self) -> int:
        """Contact episodes of every class together."""
        return self.contacts.total

    @property
    def worst_position_error(self) -> float:
        """Largest final position error [m]."""
        return max((e.position for e in self.errors.values()), default=0.0)

    @property
    def worst_angle_error(self) -> float:
        """Largest final yaw error [rad]."""
        return max((e.angle for e in self.errors.values()), default=0.0)

    @property
    def holds(self) -> bool:
        """No contact of any class, every object within the floor of its goal."""
        return (
            self.contact_count == 0
            and self.worst_position_error <= POSITION_TOL
            and self.worst_angle_error <= ANGLE_TOL
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON form (mm, rad, s)."""
        return {
            "holds": self.holds,
            "contacts": self.contacts.to_dict(),
            "contact_count": self.contact_count,
            "worst_position_error_mm": round(1000.0 * self.worst_position_error, 2),
            "worst_angle_error_rad": round(self.worst_angle_error, 4),
            "objects": {str(k): e.to_dict() for k, e in sorted(self.errors.items())},
            "tracking_error_rad": round(self.tracking_error, 4),
            "grasp_slip_mm": [round(1000.0 * s, 2) for s in self.grasp_slip],
            "sim_time_s": round(self.sim_time, 3),
            "wall_time_s": round(self.wall_time, 2),
        }


def _tcp_object(sim: SimScene, arm: str, oid: int) -> npt.NDArray[np.float64]:
    """The object's position in the arm's tool0 frame (3,) [m]."""
    d = sim.data
    tool = sim.model.body(f"{arm}_tool0").id
    body = sim.model.body(f"object_{oid}").id
    r = d.xmat[tool].reshape(3, 3)
    return r.T @ (d.xpos[body] - d.xpos[tool])


def play_step(
    sim: SimScene,
    step: Mapping[str, Any],
    *,
    settle: float = STEP_SETTLE,
    squeeze: float = CLOSE_SQUEEZE,
    log: ContactLog | None = None,
    slips: list[float] | None = None,
    on_frame: Callable[[SimScene], None] | None = None,
    frame_period: float = 0.0,
) -> float:
    """Replay one step; returns the largest joint tracking error seen [rad].

    Args:
        sim: the scene, arms where the step starts.
        step: a ``sdar-plan/1`` step with ``trajectory`` and ``gripper_events``.
        settle: time [s] the end of the trajectory is held.
        squeeze: how much narrower than the object a close is commanded [m].
        log: where to record classified contacts (none: not classified).
        slips: where to append each grasp's slip [m].
        on_frame: called every ``frame_period`` [s] of simulated time (pictures).
    """
    traj = step["trajectory"]
    t = np.asarray(traj["t"], dtype=float)
    q = np.asarray(traj["q"], dtype=float)
    qd = np.asarray(traj["qd"], dtype=float)
    events = sorted(step.get("gripper_events", []), key=lambda e: e["t"])
    moves = list(step.get("moves", []))
    # Each gripper may touch the object of its current move: the first one's until the
    # arm pre-shapes (or closes) for the next (an asynchronous block has several per arm).
    grasping: dict[str, int] = {}
    for m in moves:
        grasping.setdefault(m["arm"], int(m["object"]))
    landing: dict[int, list[tuple[float, float]]] = {}
    for m in moves:
        landing.setdefault(int(m["object"]), []).extend([tuple(m["from"][:2]), tuple(m["to"][:2])])
    dt = sim.model.opt.timestep
    n = math.ceil((t[-1] + settle) / dt)
    times = dt * np.arange(n)
    targets = np.stack([np.interp(times, t, q[:, j]) for j in range(q.shape[1])], axis=1)
    velocities = np.stack([np.interp(times, t, qd[:, j]) for j in range(q.shape[1])], axis=1)
    velocities[times > t[-1]] = 0.0
    held: dict[str, int] = {}
    grip_start: dict[str, npt.NDArray[np.float64]] = {}
    pending_grip: dict[str, float] = {}
    worst, k, next_frame = 0.0, 0, 0.0
    for i in range(n):
        now = times[i]
        while k < len(events) and events[k]["t"] <= now + 1e-9:
            e = events[k]
            arm, oid = e["arm"], int(e["object"])
            if arm not in held:
                grasping[arm] = oid  # a pre-shape or grasp starts the arm's next move
            if e["action"] == "close":
                sim.set_gripper(arm, float(e["opening"]) - squeeze)
                held[arm] = oid
                pending_grip[arm] = now + 0.6 * _dwell(events, k, t[-1])
            elif arm in held:
                if slips is not None and arm in grip_start:
                    slips.append(
                        float(np.linalg.norm(_tcp_object(sim, arm, oid) - grip_start.pop(arm)))
                    )
                sim.set_gripper(arm, float(e["opening"]))
                held.pop(arm)
            else:  # pre-shape: open to the grasp's opening
                sim.set_gripper(arm, float(e["opening"]))
            k += 1
        for arm, at in list(pending_grip.items()):
            if now >= at:
                if arm in held:
                    grip_start[arm] = _tcp_object(sim, arm, held[arm])
                pending_grip.pop(arm)
        sim.set_arm_targets(targets[i], velocities[i])
        sim.step()
        measured = sim.arm_positions()
        lag = float(np.max(np.abs(measured - targets[i])))
        worst = max(worst, lag)
        if log is not None:
            contacts = sim.contacts(grasping=grasping, held=held, landing=landing)
            if contacts:
                log.add(sim.time, contacts, q=measured, lag=lag)
            else:
                log.add(sim.time, contacts)
        if on_frame is not None and now >= next_frame:
            on_frame(sim)
            next_frame += frame_period
    return worst


def _dwell(events: list[Mapping[str, Any]], k: int, end: float) -> float:
    """Time from event k to its arm's next event or the trajectory's end [s]."""
    arm = events[k]["arm"]
    later = [e["t"] for e in events[k + 1 :] if e["t"] > events[k]["t"] and e["arm"] == arm]
    return (later[0] if later else end) - events[k]["t"]


def replay_plan(
    plan: Mapping[str, Any],
    instance: Instance,
    cell: Cell,
    *,
    squeeze: float = CLOSE_SQUEEZE,
    on_frame: Callable[[SimScene], None] | None = None,
    frame_period: float = 0.1,
) -> ReplayResult:
    """Replay a whole plan from the instance's start arrangement.

    Raises:
        ValueError: the plan has no trajectories (task-only) or no steps.
    """
    steps = list(plan.get("steps", []))
    if not steps or any(not s.get("trajectory") for s in steps):
        raise ValueError("replay needs a plan with a trajectory in every step (not task-only)")
    wall0 = time.perf_counter()
    q0 = np.asarray(steps[0]["trajectory"]["q"][0], dtype=float)
    sim = SimScene(cell, instance.objects, instance.start, q=q0)
    log = ContactLog()
    slips: list[float] = []
    worst = 0.0
    try:
        for step in steps:
            worst = max(
                worst,
                play_step(
                    sim,
                    step,
                    squeeze=squeeze,
                    log=log,
                    slips=slips,
                    on_frame=on_frame,
                    frame_period=frame_period,
                ),
            )
        sim.step(round(FINAL_SETTLE / sim.model.opt.timestep))
        states = sim.object_states()
        errors = {}
        for oid, goal in instance.goal.items():
            s = states[oid]
            # A cylinder's yaw is no property of where it stands (it spins freely when
            # released); only boxes are held to their goal's angle.
            symmetric = instance.objects[oid].shape is Shape.CYLINDER
            errors[oid] = ObjectError(
                math.hypot(s.pose.x - goal.x, s.pose.y - goal.y),
                0.0 if symmetric else abs(wrap_angle(s.pose.theta - goal.theta)),
                s.tilt,
            )
        return ReplayResult(log, errors, worst, sim.time, time.perf_counter() - wall0, slips)
    finally:
        sim.close()


def contact_classes() -> list[str]:
    """The contact class names, in report order."""
    return [k.value for k in ContactClass]
