"""Replay of a ``sdar-plan/1`` file at any time: arm joints, fingers, where every object is.

ROS-free; what the recording (``sdar record-plan``), the browser viewer and the step figures
show. Steps run back to back (``trajectory.t`` is relative to each step's start); joint
positions are interpolated linearly between the plan's samples. An object is held from its
arm's ``close`` event to the next ``open`` (rigidly in the TCP frame, as it was at the
close) and lies at the move's ``to`` pose after it. Fingers jump to each event's opening.
"""

from __future__ import annotations

import bisect
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from sdar_description.cell import Cell
from sdar_task_planner.arrangement import Instance, ObjectSpec, Pose2
from sdar_task_planner.grasp_constraints import GraspRoom

from .ur_kinematics import DH, forward_kinematics

Matrix = npt.NDArray[np.float64]
# Samples of a step's TCP path as drawn (markers, viewer, figures).
PATH_POINTS = 80


@dataclass(frozen=True, slots=True)
class Hold:
    """Object ``object_id`` held by ``arm`` over [t0, t1) [s, plan time], at ``tcp_T_object``."""

    object_id: int
    arm: str
    t0: float
    t1: float
    tcp_T_object: Matrix


@dataclass(frozen=True, slots=True)
class StepInfo:
    """One step of the plan on the global timeline [s]."""

    index: int
    start: float
    end: float
    mode: str
    kind: str
    plan_time_s: float
    moves: tuple[Mapping[str, Any], ...]


@dataclass(frozen=True, slots=True)
class PlaybackState:
    """The cell at one instant of the plan.

    Attributes:
        t: plan time [s].
        step: index of the step running (the last one after the end).
        q: (12,) arm joint positions [rad], left then right.
        finger_travel: arm → pad travel from open [m] (the ``{arm}_gripper_finger_joint``).
        poses: id → SE(2) pose on the table of every object not held.
        held: id → (4, 4) pose in ``table`` of every held object's centre.
    """

    t: float
    step: int
    q: npt.NDArray[np.float64]
    finger_travel: Mapping[str, float]
    poses: Mapping[int, Pose2]
    held: Mapping[int, Matrix]

    def planar_poses(self) -> dict[int, Pose2]:
        """Every object's SE(2) pose, held ones projected on the table plane."""
        out = dict(self.poses)
        for oid, t in self.held.items():
            out[oid] = Pose2(float(t[0, 3]), float(t[1, 3]), math.atan2(t[1, 0], t[0, 0]))
        return out


def object_matrix(spec: ObjectSpec, pose: Pose2) -> Matrix:
    """(4, 4) pose in ``table`` of an object's centre resting on the table at ``pose``."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    t = np.eye(4)
    t[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    t[:3, 3] = [pose.x, pose.y, 0.5 * spec.height]
    return t


class PlanPlayback:
    """A plan on one timeline.

    Args:
        plan: the parsed ``sdar-plan/1`` document (with trajectories).
        instance: the instance it was planned for (objects and start).
        cell: the cell (FK of the TCP, gripper range).

    Raises:
        ValueError: a task-only plan, or joint names other than the cell's.
    """

    def __init__(self, plan: Mapping[str, Any], instance: Instance, cell: Cell) -> None:
        if list(plan.get("joint_names", [])) != cell.joint_names():
            raise ValueError(
                f"plan joint_names must be the cell's {cell.joint_names()}, "
                f"got {plan.get('joint_names')}"
            )
        self.cell, self.instance, self.plan = cell, instance, plan
        self._dh = DH(cell.dh_d, cell.dh_a, cell.dh_alpha)
        ts, qs, steps = [], [], []
        start = 0.0
        for step in plan.get("steps", []):
            traj = step.get("trajectory")
            if not traj:
                raise ValueError(
                    f"step {step.get('index')} has no trajectory: a task-only plan cannot be "
                    "replayed in time (plan it with trajectories)"
                )
            t = np.asarray(traj["t"], dtype=float)
            q = np.asarray(traj["q"], dtype=float)
            if q.shape != (len(t), 12):
                raise ValueError(f"step {step.get('index')}: trajectory q must be (N, 12)")
            ts.append(start + t)
            qs.append(q)
            end = start + float(t[-1])
            steps.append(
                StepInfo(
                    int(step["index"]),
                    start,
                    end,
                    str(step.get("mode", "")),
                    str(step.get("kind", "")),
                    float(step.get("plan_time_s", 0.0)),
                    tuple(step.get("moves", ())),
                )
            )
            start = end
        if not steps:
            raise ValueError("the plan has no steps")
        self.steps: tuple[StepInfo, ...] = tuple(steps)
        self.t = np.concatenate(ts)
        self.q = np.concatenate(qs)
        self.duration = float(self.t[-1])
        self._step_starts = [s.start for s in steps]
        self._path_cache: dict[tuple[int, int], dict[str, npt.NDArray[np.float64]]] = {}
        self._build_events()

    # -- set-up ---------------------------------------------------------------------------

    @functools.cached_property
    def grasp_room(self) -> GraspRoom:
        """The cell's grasp-room model (the dependency graphs drawn over the plan use it)."""
        return GraspRoom(self.cell)

    def tcp_matrix(self, arm: str, q12: npt.ArrayLike) -> Matrix:
        """(4, 4) TCP pose of ``arm`` in ``table`` at joint positions ``q12`` (12,) [rad]."""
        k = self.cell.arms.index(arm)
        q6 = np.asarray(q12, dtype=float)[6 * k : 6 * k + 6]
        t = self.cell.bases[arm] @ forward_kinematics(self._dh, q6[None])[0]
        tcp = np.eye(4)
        tcp[:3, 3] = self.cell.gripper.tcp_offset
        return t @ tcp

    def _build_events(self) -> None:
        objects = self.instance.objects
        poses = dict(self.instance.start)
        max_open = self.cell.gripper.max_opening
        self._finger: dict[str, list[tuple[float, float]]] = {
            a: [(0.0, 0.0)] for a in self.cell.arms
        }
        self._holds: list[Hold] = []
        # (time, id, pose): where each object lies from that time on (not held).
        self._placements: dict[int, list[tuple[float, Pose2]]] = {
            i: [(-math.inf, p)] for i, p in poses.items()
        }
        for info, step in zip(self.steps, self.plan["steps"], strict=True):
            # Each release lands where its arm's next move of that object goes (an
            # asynchronous block moves an object more than once).
            targets: dict[tuple[str, int], list[Pose2]] = {}
            for m in step["moves"]:
                key = (m["arm"], int(m["object"]))
                targets.setdefault(key, []).append(Pose2(*map(float, m["to"])))
            grabbed: dict[str, tuple[int, float, Matrix]] = {}
            events = sorted(step.get("gripper_events", []), key=lambda e: float(e["t"]))
            for ev in events:
                t = info.start + float(ev["t"])
                arm, action = ev["arm"], ev["action"]
                opening = float(ev.get("opening", max_open if action == "open" else 0.0))
                self._finger[arm].append((t, max(0.0, 0.5 * (max_open - opening))))
                oid = ev.get("object")
                if action == "close" and oid is not None and int(oid) in objects:
                    oid = int(oid)
                    on_table = self._placements[oid][-1][1]
                    obj = object_matrix(objects[oid], on_table)
                    rel = np.linalg.inv(self.tcp_matrix(arm, self.q_at(t))) @ obj
                    grabbed[arm] = (oid, t, rel)
                elif action == "open" and arm in grabbed:
                    oid, t0, rel = grabbed.pop(arm)
                    self._holds.append(Hold(oid, arm, t0, t, rel))
                    queue = targets.get((arm, oid), [])
                    to = queue.pop(0) if queue else self._placements[oid][-1][1]
                    self._placements[oid].append((t, to))
            for arm, (oid, t0, rel) in grabbed.items():  # still held at the step's end
                self._holds.append(Hold(oid, arm, t0, math.inf, rel))

    # -- queries ---------------------------------------------------------------------------
    def q_at(self, t: float) -> npt.NDArray[np.float64]:
        """(12,) joint positions [rad] at plan time ``t`` [s] (clamped to the plan)."""
        t = min(max(float(t), 0.0), self.duration)
        k = int(np.searchsorted(self.t, t, side="right"))
        if k <= 0:
            return self.q[0].copy()
        if k >= len(self.t):
            return self.q[-1].copy()
        t0, t1 = self.t[k - 1], self.t[k]
        if t1 <= t0:
            return self.q[k].copy()
        a = (t - t0) / (t1 - t0)
        return (1.0 - a) * self.q[k - 1] + a * self.q[k]

    def step_at(self, t: float) -> int:
        """Index (into :attr:`steps`) of the step running at ``t`` [s]."""
        return max(0, bisect.bisect_right(self._step_starts, float(t)) - 1)

    def state_at(self, t: float) -> PlaybackState:
        """The cell at plan time ``t`` [s]."""
        t = min(max(float(t), 0.0), self.duration)
        q = self.q_at(t)
        fingers = {}
        for arm, track in self._finger.items():
            k = bisect.bisect_right([e[0] for e in track], t) - 1
            fingers[arm] = track[max(k, 0)][1]
        held: dict[int, Matrix] = {}
        tcp: dict[str, Matrix] = {}
        for h in self._holds:
            if h.t0 <= t < h.t1:
                if h.arm not in tcp:
                    tcp[h.arm] = self.tcp_matrix(h.arm, q)
                held[h.object_id] = tcp[h.arm] @ h.tcp_T_object
        poses = {}
        for oid, track in self._placements.items():
            if oid in held:
                continue
            k = bisect.bisect_right([e[0] for e in track], t) - 1
            poses[oid] = track[max(k, 0)][1]
        return PlaybackState(t, self.step_at(t), q, fingers, poses, held)

    def step_tcp_paths(
        self, index: int, *, max_points: int = PATH_POINTS
    ) -> dict[str, npt.NDArray[np.float64]]:
        """TCP positions (arm → (N, 3) [m] in ``table``) along step ``index`` of :attr:`steps`.

        At most ``max_points`` samples, spread evenly over the step's trajectory, the end
        points kept (a line in a viewer needs no 10 ms sampling).
        """
        key = (index, max_points)
        if key not in self._path_cache:
            info = self.steps[index]
            rows = np.nonzero((self.t >= info.start) & (self.t <= info.end))[0]
            if len(rows) > max_points:
                rows = rows[
                    np.unique(np.linspace(0, len(rows) - 1, max_points).round().astype(int))
                ]
            q = self.q[rows]
            tcp = np.append(self.cell.gripper.tcp_offset, 1.0)
            out = {}
            for k, arm in enumerate(self.cell.arms):
                q6 = q[:, 6 * k : 6 * k + 6]
                out[arm] = (self.cell.bases[arm] @ forward_kinematics(self._dh, q6) @ tcp)[:, :3]
            self._path_cache[key] = out
        return self._path_cache[key]

    def buffers_until(self, index: int) -> dict[int, Pose2]:
        """Buffer poses (id → pose) of the objects that lie in a buffer after step ``index``."""
        out: dict[int, Pose2] = {}
        for step in self.plan["steps"][: index + 1]:
            for m in step.get("moves", []):
                oid = int(m["object"])
                if m.get("buffer"):
                    out[oid] = Pose2(*map(float, m["to"]))
                else:
                    out.pop(oid, None)
        return out
