"""SDAR-M (paper Alg. 2): pick the best candidate sub-task and plan its dual-arm motion.

For every candidate SDAR-T offers, each arm's options (grasp × target, buffers
sampled where needed) go through one batched IK call; options are ranked by an
estimated synchronised duration, pairs are checked for collisions at their key
configurations (SELECTBESTTASK), and the best pair is planned as six
synchronous phases — transit, descend, (close) lift, transfer, descend, (open)
retreat — each a 12-DoF path (direct, else OMPL) timed with Ruckig.
Fallbacks: ARMUNTANGLE (both arms first to their retract configurations, then
plan again), then sequential single-arm execution; then the next candidate.
"""

from __future__ import annotations

import enum
import itertools
import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from sdar_description.cell import Cell
from sdar_task_planner.arrangement import ObjectSpec, Pose2
from sdar_task_planner.buffers import sample_buffers
from sdar_task_planner.geometry import footprints_conflict
from sdar_task_planner.sdar_t import ARMS, ArmAction, ArmTask, SubTask, SubTaskKind, TaskPlan

from .arm_ik import arm_ik
from .collision import CollisionScene
from .grasps import Grasp, finger_extent, fingers_clear, sample_grasps
from .path_planning import PathOptions, densify, plan_path, polyline_free
from .timing import TimedTrajectory, concatenate, hold, time_polyline

_log = logging.getLogger(__name__)


class Mode(enum.Enum):
    """How a step was executed (plan-file ``mode``)."""

    SYNCHRONOUS = "synchronous"
    UNTANGLED = "untangled"
    SEQUENTIAL = "sequential"


class StepStatus(enum.Enum):
    """Outcome of planning one step."""

    SUCCESS = 0
    INVALID_REQUEST = 1
    START_IN_COLLISION = 2
    NO_FEASIBLE_GRASP = 3
    PLANNING_FAILED = 4


@dataclass(frozen=True, slots=True)
class MotionOptions:
    """SDAR-M options.

    Attributes:
        approach_angles: grasp tilt schedule [rad], top-down first (Fig. 3).
        cylinder_yaws: closing directions sampled around a cylinder.
        buffer_candidates: k buffer poses sampled per buffered object.
        options_per_arm: best single-arm options kept for pairing.
        gripper_time: dwell while a gripper closes or opens [s].
        collision_margin: clearance [m] every planned state keeps (the checker's is 0).
        dt: trajectory sample period [s].
        allow_fallbacks: use ARMUNTANGLE and sequential mode.
        together_budget: time [s] into a step after which no further candidate is tried
            for synchronous motion before the fallbacks (the first one always is).
        straight_tolerance: how far [m] a direct leg's TCP may stray from the straight
            line between its ends (vertical descents beside objects).
        path: path-planning options.
    """

    approach_angles: tuple[float, ...] = (0.0, 0.3, 0.6)
    cylinder_yaws: int = 8
    buffer_candidates: int = 6
    options_per_arm: int = 8
    gripper_time: float = 1.0  # a 2F-85 needs ~0.6 s to close fully; slack for the driver
    collision_margin: float = 0.003
    dt: float = 0.01
    allow_fallbacks: bool = True
    together_budget: float = 1.5
    straight_tolerance: float = 0.0005
    path: PathOptions = field(default_factory=lambda: PathOptions(resolution=0.01))


@dataclass(frozen=True)
class ArmOption:
    """One arm's instantiated task: object, grasp, target and the four key configurations."""

    arm: str
    object_id: int
    grasp: Grasp
    from_pose: Pose2
    to_pose: Pose2
    to_buffer: bool
    q: npt.NDArray[np.float64]  # (4, 6): pre-pick, pick, pre-place, place [rad]
    cost: float


@dataclass(frozen=True)
class GripperEvent:
    """A gripper command at ``t`` [s] from the step's start."""

    t: float
    arm: str
    action: str  # "close" | "open"
    object_id: int
    opening: float  # finger opening after the command [m]


@dataclass
class StepResult:
    """SDAR-M's answer for one step."""

    status: StepStatus
    message: str = ""
    sub_task: SubTask | None = None
    candidate_index: int = -1
    mode: Mode | None = None
    options: dict[str, ArmOption] = field(default_factory=dict)
    trajectory: TimedTrajectory | None = None
    gripper_events: list[GripperEvent] = field(default_factory=list)
    ik_time_s: float = 0.0
    motion_time_s: float = 0.0
    plan_time_s: float = 0.0

    @property
    def final_q(self) -> npt.NDArray[np.float64]:
        """Configuration (12,) at the end of the step [rad]."""
        assert self.trajectory is not None
        return self.trajectory.q[-1]


class _StepBuilder:
    """A step's trajectory and gripper events, built leg by leg.

    Every leg is collision-checked against the planner's scene as it stands when the leg
    is added.
    """

    def __init__(self, planner: MotionPlanner, q: np.ndarray):
        self.planner, self.q = planner, q
        self.events: list[GripperEvent] = []
        self.parts: list[TimedTrajectory] = []

    def leg(self, target: np.ndarray, *, direct: bool) -> bool:
        """Move to ``target`` (straight only when ``direct``, else OMPL); False if blocked."""
        path = self.planner._path(self.q, target, direct_only=direct)
        timed = None if path is None else self.planner._timed_checked(path)
        if timed is None:
            return False
        self.parts.append(timed)
        self.q = target
        return True

    def gripper(self, action: str, options: Mapping[str, ArmOption]) -> None:
        """Close on (or open around) each option's object, both arms at rest."""
        t = sum(p.duration for p in self.parts)
        for arm, opt in options.items():
            width = opt.grasp.width if action == "close" else opt.grasp.opening
            self.events.append(GripperEvent(t, arm, action, opt.object_id, width))
        opts = self.planner.options
        self.parts.append(hold(self.q, opts.gripper_time, opts.dt))

    def result(self) -> tuple[TimedTrajectory, list[GripperEvent]]:
        return concatenate(self.parts), self.events


class MotionPlanner:
    """SDAR-M for one cell and one set of objects."""

    def __init__(
        self,
        cell: Cell,
        objects: Mapping[int, ObjectSpec],
        options: MotionOptions | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.cell = cell
        self.objects = dict(objects)
        self.options = options or MotionOptions()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.scene = CollisionScene(cell, objects, margin=self.options.collision_margin)
        self.lower, self.upper = cell.planning_bounds()
        g = cell.gripper
        # Room a finger pad needs beside an object [m] (buffers keep it from later goals).
        tip = finger_extent(cell, g.max_opening)
        self._finger_room = (
            tip.outer - tip.inner + g.finger_clearance + self.options.collision_margin
        )
        self._grasps = {
            oid: sample_grasps(
                cell,
                spec,
                approach_angles=self.options.approach_angles,
                cylinder_yaws=self.options.cylinder_yaws,
            )
            for oid, spec in objects.items()
        }
        # Finger opening [m] each gripper was last left at (fully open at start-up).
        self.openings = {arm: cell.gripper.max_opening for arm in ARMS}

    # -- scene helpers ----------------------------------------------------------------------
    def _scene_state(
        self,
        on_table: Mapping[int, Pose2],
        held: Mapping[str, ArmOption] | None = None,
        openings: Mapping[str, float] | None = None,
    ) -> None:
        for arm in ARMS:
            self.scene.detach(arm)
        self.scene.set_object_poses(on_table)
        for arm, opt in (held or {}).items():
            self.scene.set_fingers(arm, opt.grasp.width)
            self.scene.attach(arm, opt.object_id, np.linalg.inv(opt.grasp.object_T_tcp))
        for arm in ARMS:
            if arm not in (held or {}):
                self.scene.set_fingers(arm, (openings or {}).get(arm, self.openings[arm]))

    # -- entry point ------------------------------------------------------------------------
    def plan_step(
        self,
        task_plan: TaskPlan,
        current: Mapping[int, Pose2],
        goal: Mapping[int, Pose2],
        q_start: npt.ArrayLike,
    ) -> StepResult:
        """Choose and plan one candidate of ``task_plan`` (both arms TO_START).

        Args:
            task_plan: SDAR-T's candidates, best first.
            current: poses of every object on the table.
            goal: goal poses (buffers avoid the goals of unfinished objects).
            q_start: current 12 joint positions [rad], left then right.
        """
        t_all = time.perf_counter()
        q_start = np.asarray(q_start, dtype=float)
        if q_start.shape != (12,) or not np.all(np.isfinite(q_start)):
            return StepResult(
                StepStatus.INVALID_REQUEST,
                f"joint state must be 12 finite values, got shape {q_start.shape}",
            )
        unknown = sorted(set(current) - set(self.objects))
        if unknown:
            return StepResult(StepStatus.INVALID_REQUEST, f"unknown object id(s) {unknown}")
        if not task_plan.candidates:
            return StepResult(StepStatus.INVALID_REQUEST, "the task plan has no candidates")
        self._scene_state(current, openings=self.openings)
        if self.scene.in_collision(q_start):
            pairs = self.scene.colliding_pairs(q_start)
            return StepResult(
                StepStatus.START_IN_COLLISION, f"start configuration in collision: {pairs[:3]}"
            )
        ik_time = motion_time = 0.0
        reasons = []
        candidates = list(task_plan.candidates)
        # Pass 1 looks for synchronous motion (ARMUNTANGLE allowed) over every candidate,
        # within together_budget; only then does pass 2 let them fall back to one arm at a
        # time (sequential pairs, swaps placed one arm after the other) and to single-object
        # steps — the fallbacks cost execution time, another candidate often does not.
        fallbacks = self.options.allow_fallbacks
        together = (Mode.SYNCHRONOUS, Mode.UNTANGLED) if fallbacks else (Mode.SYNCHRONOUS,)
        passes = [(candidates, False)]
        if fallbacks:
            extra = self._single_arm_candidates(candidates, current, goal)
            passes.append((candidates + extra, True))
        tried: dict[int, list[dict[str, ArmOption]]] = {}  # pass-1 pairs that did not plan
        attempts = [(i, c, seq) for cands, seq in passes for i, c in enumerate(cands)]
        for index, candidate, sequential in attempts:
            late = time.perf_counter() - t_all > self.options.together_budget
            if not sequential and tried and fallbacks and late:
                continue  # on to the fallbacks: the others get all modes there
            if sequential and index in tried:
                pairs, modes = tried[index], (Mode.SEQUENTIAL,)
            else:
                t0 = time.perf_counter()
                pairs, why = self._select(
                    candidate, current, goal, q_start, allow_sequential=sequential
                )
                ik_time += time.perf_counter() - t0
                modes = (*together, Mode.SEQUENTIAL) if sequential else together
                if not pairs:
                    if sequential or not fallbacks:
                        reasons.append(f"candidate {index} {candidate.object_ids}: {why}")
                    continue
                if not sequential:
                    tried[index] = pairs
            t0 = time.perf_counter()
            for options in pairs:
                result = self._plan_motion(options, current, q_start, modes)
                if result is not None:
                    motion_time += time.perf_counter() - t0
                    for arm, opt in result.options.items():
                        self.openings[arm] = opt.grasp.opening
                    result.sub_task, result.candidate_index = candidate, index
                    result.ik_time_s, result.motion_time_s = ik_time, motion_time
                    result.plan_time_s = time.perf_counter() - t_all
                    _log.debug(
                        "candidate %d %s planned %s in %.3f s",
                        index,
                        candidate.object_ids,
                        result.mode.value,
                        result.plan_time_s,
                    )
                    return result
            motion_time += time.perf_counter() - t0
            reasons.append(f"candidate {index} {candidate.object_ids}: motion planning failed")
        _log.debug("no candidate could be planned: %s", reasons)
        status = (
            StepStatus.NO_FEASIBLE_GRASP
            if all("no collision-free" in r or "unreachable" in r for r in reasons)
            else StepStatus.PLANNING_FAILED
        )
        return StepResult(
            status,
            "; ".join(reasons[:4]),
            ik_time_s=ik_time,
            motion_time_s=motion_time,
            plan_time_s=time.perf_counter() - t_all,
        )

    def _goal_reachable(
        self, oid: int, current: Mapping[int, Pose2], goal: Mapping[int, Pose2]
    ) -> bool:
        """True when some arm has a grasp (IK, collision-free key poses) at the goal."""
        placed = dict(current)
        placed[oid] = goal[oid]
        neighbours = {j: p for j, p in current.items() if j != oid}
        for k, arm in enumerate(ARMS):
            seed = self.cell.home_q[6 * k : 6 * k + 6]
            if self._arm_options(arm, oid, [goal[oid]], False, placed, seed, neighbours):
                return True
        return False

    def _buffer_near(
        self, oid: int, current: Mapping[int, Pose2], goal: Mapping[int, Pose2]
    ) -> tuple[float, float]:
        """Where a buffer is sought: by the goal, or half-way for a hand-over.

        A buffered object whose goal is already free is being handed over (see
        :meth:`_single_arm_candidates`).
        """
        g, c = goal[oid], current[oid]
        free = not any(
            footprints_conflict(
                self.objects[oid], g, self.objects[j], p, margin=self.cell.tabletop.clearance
            )
            for j, p in current.items()
            if j != oid
        )
        return (0.5 * (g.x + c.x), 0.5 * (g.y + c.y)) if free else (g.x, g.y)

    def _regraspable(
        self,
        oid: int,
        targets: list[Pose2],
        remaining: Mapping[int, Pose2],
        extra: tuple[tuple[ObjectSpec, Pose2], ...],
        goal: Mapping[int, Pose2],
    ) -> list[Pose2]:
        """Buffers first from which the object can be picked with a grasp its goal leaves free.

        A grasp keeps its place on the object from pick to place, so an object whose
        free grasps at a buffer are all blocked at its goal (by the objects at their
        goals) could only go from buffer to buffer. Buffers where some grasp that is
        free at the goal is also free are kept; when there is none, all are.
        """
        spec = self.objects[oid]
        at_goals = {j: p for j, p in goal.items() if j != oid}
        for_goal = [
            g
            for g in self._grasps[oid]
            if fingers_clear(
                self.cell, g, spec, goal[oid], objects=self.objects, neighbours=at_goals
            )
        ]
        if not for_goal:
            return targets
        objects = dict(self.objects)
        neighbours = dict(remaining)
        for k, (other, pose) in enumerate(extra):
            objects[-2 - k] = other
            neighbours[-2 - k] = pose
        neighbours.pop(oid, None)

        def regraspable(pose: Pose2) -> bool:
            return any(
                fingers_clear(self.cell, g, spec, pose, objects=objects, neighbours=neighbours)
                for g in for_goal
            )

        count = self.options.buffer_candidates
        good = [t for t in targets if regraspable(t)]
        return good[:count] if good else targets[:count]

    def _single_arm_candidates(
        self, candidates: list[SubTask], current: Mapping[int, Pose2], goal: Mapping[int, Pose2]
    ) -> list[SubTask]:
        """Last resort: one object of the candidates alone, the other arm retracted.

        The object goes to its goal when that is free of every other object, else to a
        buffer. It costs a step but keeps the rearrangement going when no pair works.
        """
        out, seen = [], set()
        for candidate in candidates:
            for oid in candidate.object_ids:
                if oid in seen:
                    continue
                seen.add(oid)
                blocked = any(
                    footprints_conflict(
                        self.objects[oid],
                        goal[oid],
                        self.objects[j],
                        p,
                        margin=self.cell.tabletop.clearance,
                    )
                    for j, p in current.items()
                    if j != oid
                )
                task = ArmTask.move(oid, to_buffer=blocked)
                near_left = current[oid].x + goal[oid].x <= 0.0
                arms = [
                    SubTask(SubTaskKind.SINGLE, task, ArmTask.retract()),
                    SubTask(SubTaskKind.SINGLE, ArmTask.retract(), task),
                ]
                out += arms if near_left else arms[::-1]
                if not blocked and self._goal_reachable(oid, current, goal):
                    # Hand-over: when no arm can carry it all the way, the arm on its
                    # side puts it down half-way (a buffer near the midpoint) and a later
                    # step takes it on from there. Only towards a goal some arm can reach
                    # (else it would be relayed forever).
                    relay = ArmTask.move(oid, to_buffer=True)
                    start_left = current[oid].x <= 0.0
                    out.append(
                        SubTask(SubTaskKind.SINGLE, relay, ArmTask.retract())
                        if start_left
                        else SubTask(SubTaskKind.SINGLE, ArmTask.retract(), relay)
                    )
        return out

    # -- SELECTBESTTASK ---------------------------------------------------------------------
    def _arm_options(
        self,
        arm: str,
        oid: int,
        targets: list[Pose2],
        to_buffer: bool,
        current: Mapping[int, Pose2],
        seed: npt.NDArray[np.float64],
        neighbours_at_place: Mapping[int, Pose2],
    ) -> list[ArmOption]:
        spec = self.objects[oid]
        start = current[oid]
        neighbours = {j: p for j, p in current.items() if j != oid}
        grasps = [
            g
            for g in self._grasps[oid]
            if fingers_clear(self.cell, g, spec, start, objects=self.objects, neighbours=neighbours)
        ]
        combos = [
            (g, t)
            for g in grasps
            for t in targets
            if fingers_clear(
                self.cell, g, spec, t, objects=self.objects, neighbours=neighbours_at_place
            )
        ]
        if not combos:
            return []
        lift = np.eye(4)
        lift[2, 3] = self.cell.approach_height
        poses = []
        for g, target in combos:
            pick, place = g.tcp_at(spec, start), g.tcp_at(spec, target)
            poses += [lift @ pick, pick, lift @ place, place]
        q, usable = arm_ik(self.cell, arm, np.array(poses), seed=seed)
        q = q.reshape(len(combos), 4, 8, 6)
        usable = usable.reshape(len(combos), 4, 8)
        out = []
        for k, (g, target) in enumerate(combos):
            chosen, ref, cost = [], seed, 0.0
            for stage in range(4):
                dist = np.where(
                    usable[k, stage],
                    np.max(np.abs(q[k, stage] - ref) / self.cell.limits.velocity, axis=1),
                    np.inf,
                )
                b = int(np.argmin(dist))
                if not np.isfinite(dist[b]) or (stage in (1, 3) and dist[b] > 0.5):
                    break  # a vertical descent must stay on one IK branch
                chosen.append(q[k, stage, b])
                cost += float(dist[b])
                ref = q[k, stage, b]
            if len(chosen) == 4:
                out.append(
                    ArmOption(
                        arm,
                        oid,
                        g,
                        start,
                        target,
                        to_buffer,
                        np.array(chosen),
                        cost + 0.3 * g.approach_angle,
                    )
                )
        out.sort(key=lambda o: o.cost)
        return out[: self.options.options_per_arm]

    def _select(
        self,
        candidate: SubTask,
        current: Mapping[int, Pose2],
        goal: Mapping[int, Pose2],
        q_start: npt.NDArray[np.float64],
        *,
        allow_sequential: bool = True,
    ) -> tuple[list[dict[str, ArmOption]], str]:
        """Ranked collision-checked option pairs for one candidate, or a reason.

        With ``allow_sequential`` a candidate without any synchronous pair may return
        pairs that are only feasible one arm at a time.
        """
        lifted = set(candidate.object_ids)
        remaining = {i: p for i, p in current.items() if i not in lifted}
        unfinished = {
            j: goal[j]
            for j in goal
            if j in current and not current[j].close_to(goal[j], position_tol=1e-4, angle_tol=1e-4)
        }
        per_arm: dict[str, list[ArmOption | None]] = {}
        seeds = {"left": q_start[:6], "right": q_start[6:]}
        goal_targets = []
        order = sorted(ARMS, key=lambda a: candidate.arm(a).to_buffer)
        for arm in order:
            task = candidate.arm(arm)
            if task.action is not ArmAction.PICK_AND_PLACE or task.object_id is None:
                per_arm[arm] = [None]
                continue
            oid = task.object_id
            if task.to_buffer:
                extra = tuple((self.objects[o], p) for o, p in goal_targets)
                targets = sample_buffers(
                    self.objects[oid],
                    objects=self.objects,
                    occupied=remaining,
                    avoid_goals={j: p for j, p in unfinished.items() if j != oid},
                    limits=self.cell.tabletop,
                    near=self._buffer_near(oid, current, goal),
                    rng=self.rng,
                    count=3 * self.options.buffer_candidates,
                    extra_occupied=extra,
                    goal_margin=self._finger_room,
                )
                if not targets:
                    return [], f"no free buffer for object {oid}"
                targets = self._regraspable(oid, targets, remaining, extra, goal)
            else:
                targets = [goal[oid]]
                goal_targets.append((oid, goal[oid]))
            neighbours = dict(remaining)
            for o, p in goal_targets:
                if o != oid:
                    neighbours[o] = p
            opts = self._arm_options(
                arm, oid, targets, task.to_buffer, current, seeds[arm], neighbours
            )
            if not opts:
                return [], f"object {oid} unreachable by the {arm} arm with any grasp"
            per_arm[arm] = opts
        pairs = []
        for lo in per_arm["left"]:
            for ro in per_arm["right"]:
                if (
                    lo is not None
                    and ro is not None
                    and lo.to_buffer
                    and ro.to_buffer
                    and lo.to_pose.close_to(ro.to_pose, position_tol=0.08, angle_tol=10.0)
                ):
                    continue  # two buffers on the same spot
                pairs.append({k: v for k, v in (("left", lo), ("right", ro)) if v is not None})
        pairs.sort(key=lambda p: max((o.cost for o in p.values()), default=0.0))
        checked = []
        for p in pairs:
            idle = "retract" if len(p) == 1 else "stay"  # one object: the other arm retracts
            if self._key_configurations_free(p, current, q_start, idle=idle):
                checked.append(p)
                if len(checked) >= 3:
                    break
        if not checked and allow_sequential and self.options.allow_fallbacks and len(per_arm) == 2:
            # No synchronous pair: keep pairs whose arms are each free alone (sequential),
            # the second arm checked in the arrangement the first one leaves.
            for p in pairs:
                if len(p) == 2 and self._sequential_free(p, current, q_start):
                    checked.append(p)
                    if len(checked) >= 3:
                        break
        if not checked:
            return [], "no collision-free pair of grasps (arm-arm or arm-object at pick/place)"
        return checked, ""

    def _configs(
        self,
        options: Mapping[str, ArmOption],
        stage: int,
        q_start: npt.NDArray[np.float64],
        *,
        idle: str = "stay",
    ) -> np.ndarray:
        q = q_start.copy()
        for k, arm in enumerate(ARMS):
            if arm in options:
                q[6 * k : 6 * k + 6] = options[arm].q[stage]
            elif idle == "retract":
                q[6 * k : 6 * k + 6] = self.cell.retract
        return q

    def _key_configurations_free(
        self,
        options: Mapping[str, ArmOption],
        current: Mapping[int, Pose2],
        q_start,
        *,
        idle: str = "stay",
    ) -> bool:
        def at(stages):
            return (self._configs(options, s, q_start, idle=idle) for s in stages)

        if not self._all_free(at((0, 1)), current, openings=self._grasp_openings(options)):
            return False
        lifted = {o.object_id for o in options.values()}
        after_pick = {i: p for i, p in current.items() if i not in lifted}
        if not self._all_free(at((0, 1, 2, 3)), after_pick, held=options):
            return False
        # Released: the fingers open to the grasp opening around the placed objects (the
        # 2F-85's linkage spreads wider than its pads, into taller neighbours).
        placed = dict(after_pick)
        placed.update({o.object_id: o.to_pose for o in options.values()})
        return self._all_free(at((3, 2)), placed, openings=self._grasp_openings(options))

    def _all_free(
        self,
        qs,
        on_table: Mapping[int, Pose2],
        *,
        held: Mapping[str, ArmOption] | None = None,
        openings: Mapping[str, float] | None = None,
    ) -> bool:
        """True when every configuration of ``qs`` is free in the given scene state."""
        self._scene_state(on_table, held=held, openings=openings)
        return not any(self.scene.in_collision(q) for q in qs)

    def _grasp_openings(self, options: Mapping[str, ArmOption]) -> dict[str, float]:
        """Each arm's finger opening once the acting ones are pre-shaped for ``options``."""
        return {a: options[a].grasp.opening if a in options else self.openings[a] for a in ARMS}

    def _sequential_free(
        self, options: Mapping[str, ArmOption], current: Mapping[int, Pose2], q_start
    ) -> bool:
        order = self._sequential_order(options, current)
        if order is None:
            return self._swap_order(options, current, q_start) is not None
        first, second = order
        if not self._key_configurations_free(
            {first: options[first]}, current, q_start, idle="retract"
        ):
            return False
        after = dict(current)
        after[options[first].object_id] = options[first].to_pose
        return self._key_configurations_free(
            {second: options[second]}, after, q_start, idle="retract"
        )

    def _sequential_order(
        self, options: Mapping[str, ArmOption], current: Mapping[int, Pose2]
    ) -> tuple[str, str] | None:
        """Arm order for sequential execution, or None when neither order works (a swap).

        An arm whose target overlaps the other arm's object must wait for it.
        """

        def blocks(first: str, second: str) -> bool:
            a, b = options[first], options[second]
            return footprints_conflict(
                self.objects[a.object_id],
                a.to_pose,
                self.objects[b.object_id],
                current[b.object_id],
                margin=self.cell.tabletop.clearance,
            )

        for order in (("left", "right"), ("right", "left")):
            if not blocks(*order):
                return order
        return None

    # -- motion -----------------------------------------------------------------------------
    def _plan_motion(
        self,
        options: dict[str, ArmOption],
        current: Mapping[int, Pose2],
        q_start: npt.NDArray[np.float64],
        modes: tuple[Mode, ...],
    ) -> StepResult | None:
        """The first of ``modes`` that plans ``options``, as a step result (None: none)."""
        idle = "retract" if len(options) == 1 else "stay"  # one object left: other arm retracts
        for mode in modes:
            if mode is Mode.SEQUENTIAL:
                plan = self._sequential(options, current, q_start) if len(options) == 2 else None
            else:
                untangle = mode is Mode.UNTANGLED
                plan = self._phases(options, current, q_start, untangle=untangle, idle=idle)
            if plan is not None:
                traj, events = plan
                return StepResult(
                    StepStatus.SUCCESS,
                    "",
                    mode=mode,
                    options=options,
                    trajectory=traj,
                    gripper_events=events,
                )
        return None

    def _timed_checked(self, path: np.ndarray) -> TimedTrajectory | None:
        """Ruckig timing of a path, None unless every replayed state is collision-free."""
        timed = self._time(path)
        if self.scene.in_collision_batch(densify(timed.q)).any():
            return None
        return timed

    def _time(self, waypoints: np.ndarray) -> TimedTrajectory:
        lim = self.cell.limits
        return time_polyline(
            waypoints,
            max_velocity=np.concatenate([lim.velocity] * 2),
            max_acceleration=np.concatenate([lim.acceleration] * 2),
            max_jerk=np.concatenate([lim.jerk] * 2),
            dt=self.options.dt,
        )

    def _path(
        self, qa: np.ndarray, qb: np.ndarray, *, direct_only: bool = False
    ) -> np.ndarray | None:
        if direct_only:
            path = self._straight_tcp_path(qa, qb)
            if polyline_free(self.scene, path, self.options.path.resolution):
                return path
            return None
        return plan_path(
            self.scene, qa, qb, lower=self.lower, upper=self.upper, options=self.options.path
        )

    def _straight_tcp_path(self, qa: np.ndarray, qb: np.ndarray, depth: int = 0) -> np.ndarray:
        """Joint waypoints (K, 12) from qa to qb whose TCPs follow straight lines.

        A straight joint-space segment bends the TCP's path (by up to 5 mm over an 8 cm
        descent), more than the fingers' room beside an object allows; the segment is
        halved at an IK solution on the straight TCP line until each piece's midpoint
        strays less than ``straight_tolerance`` from it.
        """
        mid_q = 0.5 * (qa + qb)
        out = mid_q.copy()
        bent = False
        for k, arm in enumerate(ARMS):
            sl = slice(6 * k, 6 * k + 6)
            if np.max(np.abs(qb[sl] - qa[sl])) < 1e-9:
                continue
            ta, tb = self.scene.tcp_pose(qa, arm), self.scene.tcp_pose(qb, arm)
            line = 0.5 * (ta[:3, 3] + tb[:3, 3])
            if np.linalg.norm(self.scene.tcp_pose(mid_q, arm)[:3, 3] - line) <= (
                self.options.straight_tolerance
            ):
                continue
            target = tb.copy()
            target[:3, 3] = line
            # The grasps' vertical legs keep the TCP's orientation: interpolate it only when
            # both ends agree (else the plain midpoint stays).
            if np.abs(ta[:3, :3] - tb[:3, :3]).max() > 1e-6:
                continue
            q, usable = arm_ik(self.cell, arm, target[None], seed=mid_q[sl])
            if not usable[0].any():
                continue
            dist = np.where(usable[0], np.max(np.abs(q[0] - mid_q[sl]), axis=1), np.inf)
            b = int(np.argmin(dist))
            if dist[b] > 0.2:  # another IK branch: keep the joint-space midpoint
                continue
            out[sl] = q[0, b]
            bent = True
        if not bent or depth >= 3:
            return np.stack([qa, qb])
        first = self._straight_tcp_path(qa, out, depth + 1)
        second = self._straight_tcp_path(out, qb, depth + 1)
        return np.concatenate([first, second[1:]])

    def _phases(
        self,
        options: Mapping[str, ArmOption],
        current: Mapping[int, Pose2],
        q_start: np.ndarray,
        *,
        untangle: bool,
        idle: str = "stay",
    ) -> tuple[TimedTrajectory, list[GripperEvent]] | None:
        """The six synchronous phases (optionally preceded by ARMUNTANGLE)."""
        steps = _StepBuilder(self, q_start)
        transit = self._grasp_openings(options)
        lifted = {o.object_id for o in options.values()}
        after_pick = {i: p for i, p in current.items() if i not in lifted}
        placed = dict(after_pick)
        placed.update({o.object_id: o.to_pose for o in options.values()})

        def leg(target_stage: int, *, direct: bool) -> bool:
            target = self._configs(options, target_stage, q_start, idle=idle)
            return steps.leg(target, direct=direct)

        above_pick = self._configs(options, 0, q_start, idle=idle)
        if not self._transit_pre_shaped(steps, options, current, above_pick, untangle=untangle):
            return None
        if not leg(1, direct=True):
            return None
        steps.gripper("close", options)
        self._scene_state(after_pick, held=options, openings=transit)
        if not leg(0, direct=True) or not leg(2, direct=False) or not leg(3, direct=True):
            return None
        steps.gripper("open", options)
        self._scene_state(placed, openings=transit)
        if not leg(2, direct=True):
            return None
        return steps.result()

    def _transit_pre_shaped(
        self,
        steps: _StepBuilder,
        options: Mapping[str, ArmOption],
        on_table: Mapping[int, Pose2],
        target: np.ndarray,
        *,
        untangle: bool = False,
    ) -> bool:
        """Transit to ``target`` (via retract when ``untangle``), the grippers pre-shaped.

        Each acting gripper opens to its grasp opening: as the step starts when that is
        free for every mix of old and new openings (the grippers do not move in step, and
        the plan checker tries each event in turn), else on arrival, both arms at rest.
        """
        old, new = dict(self.openings), self._grasp_openings(options)
        early = self._openings_free(steps.q, on_table, old, new)
        if early:
            steps.events += [
                GripperEvent(0.0, a, "open", o.object_id, o.grasp.opening)
                for a, o in options.items()
            ]
        self._scene_state(on_table, openings=new if early else old)
        if untangle and not steps.leg(self.cell.retract_q, direct=False):
            return False
        if not steps.leg(target, direct=False):
            return False
        if not early:
            if not self._openings_free(steps.q, on_table, old, new):
                return False
            steps.gripper("open", options)
            self._scene_state(on_table, openings=new)
        return True

    def _openings_free(
        self,
        q: np.ndarray,
        on_table: Mapping[int, Pose2],
        old: Mapping[str, float],
        new: Mapping[str, float],
    ) -> bool:
        """True when ``q`` is collision-free for every mix of old and new finger openings."""
        moving = [a for a in ARMS if abs(old[a] - new[a]) > 1e-9]
        for mix in itertools.product((False, True), repeat=len(moving)):
            openings = dict(old)
            openings.update({a: new[a] for a, use_new in zip(moving, mix, strict=True) if use_new})
            if not self._all_free([q], on_table, openings=openings):
                return False
        return True

    def _sequential(
        self, options: dict[str, ArmOption], current: Mapping[int, Pose2], q_start: np.ndarray
    ) -> tuple[TimedTrajectory, list[GripperEvent]] | None:
        """One arm acts while the other waits at retract, then the other (Alg. 2 l. 17-20).

        A swap (each target under the other arm's object) cannot go one arm after the
        other; it is picked by both arms together and placed one arm at a time instead.
        """
        order = self._sequential_order(options, current)
        if order is None:
            order = self._swap_order(options, current, q_start)
            return None if order is None else self._swap_in_hand(options, current, q_start, order)
        saved_openings = dict(self.openings)
        try:
            return self._sequential_halves(options, current, q_start, order)
        finally:
            self.openings = saved_openings  # plan_step records the openings on success

    def _arm_stages(
        self, options: Mapping[str, ArmOption], stages: Mapping[str, int | None]
    ) -> np.ndarray:
        """12 joints, each arm at key configuration ``stages[arm]`` (None: retract)."""
        q = np.empty(12)
        for k, arm in enumerate(ARMS):
            stage = stages[arm]
            q[6 * k : 6 * k + 6] = self.cell.retract if stage is None else options[arm].q[stage]
        return q

    def _swap_order(
        self, options: Mapping[str, ArmOption], current: Mapping[int, Pose2], q_start
    ) -> tuple[str, str] | None:
        """Placing order of a swap held in both hands whose key configurations are free.

        Both arms pick and lift together; the first places while the second holds its
        object at retract, then the first waits at retract while the second places.
        """
        openings = self._grasp_openings(options)
        lifted = {o.object_id for o in options.values()}
        after_pick = {i: p for i, p in current.items() if i not in lifted}
        together = (self._configs(options, s, q_start) for s in (0, 1))
        if not self._all_free(together, current, openings=openings):
            return None
        if not self._all_free([self._configs(options, 0, q_start)], after_pick, held=options):
            return None
        for first, second in (("left", "right"), ("right", "left")):
            first_places = (self._arm_stages(options, {first: s, second: None}) for s in (2, 3))
            if not self._all_free(first_places, after_pick, held=options):
                continue
            placed = dict(after_pick)
            placed[options[first].object_id] = options[first].to_pose
            second_places = (self._arm_stages(options, {first: None, second: s}) for s in (2, 3))
            held = {second: options[second]}
            if not self._all_free(second_places, placed, held=held, openings=openings):
                continue
            return first, second
        return None

    def _swap_in_hand(
        self,
        options: Mapping[str, ArmOption],
        current: Mapping[int, Pose2],
        q_start: np.ndarray,
        order: tuple[str, str],
    ) -> tuple[TimedTrajectory, list[GripperEvent]] | None:
        """A swap: pick both, lift, place one arm at a time (see :meth:`_swap_order`)."""
        first, second = order
        openings = self._grasp_openings(options)
        steps = _StepBuilder(self, q_start)
        lifted = {o.object_id for o in options.values()}
        placed = {i: p for i, p in current.items() if i not in lifted}

        def both(stage: int) -> np.ndarray:
            return self._configs(options, stage, q_start)

        def at(first_stage: int | None, second_stage: int | None) -> np.ndarray:
            return self._arm_stages(options, {first: first_stage, second: second_stage})

        if not self._transit_pre_shaped(steps, options, current, both(0)):
            return None
        if not steps.leg(both(1), direct=True):
            return None
        steps.gripper("close", options)
        self._scene_state(placed, held=options)
        if not steps.leg(both(0), direct=True):
            return None
        if not steps.leg(at(2, None), direct=False) or not steps.leg(at(3, None), direct=True):
            return None
        steps.gripper("open", {first: options[first]})
        placed[options[first].object_id] = options[first].to_pose
        self._scene_state(placed, held={second: options[second]}, openings=openings)
        if not (
            steps.leg(at(2, None), direct=True)
            and steps.leg(at(None, 2), direct=False)
            and steps.leg(at(None, 3), direct=True)
        ):
            return None
        steps.gripper("open", {second: options[second]})
        placed[options[second].object_id] = options[second].to_pose
        self._scene_state(placed, openings=openings)
        if not steps.leg(at(None, 2), direct=True):
            return None
        return steps.result()

    def _sequential_halves(self, options, current, q_start, order):
        parts, events = [], []
        q = q_start
        state = dict(current)
        for arm in order:
            single = {arm: options[arm]}
            other = 6 if arm == "left" else 0
            q_ready = q.copy()
            q_ready[other : other + 6] = self.cell.retract
            self._scene_state(state)
            path = self._path(q, q_ready)
            timed = None if path is None else self._timed_checked(path)
            if timed is None:
                return None
            parts.append(timed)
            plan = self._phases(single, state, q_ready, untangle=False, idle="retract")
            if plan is None:
                return None
            traj, evs = plan
            offset = sum(p.duration for p in parts)
            events += [
                GripperEvent(e.t + offset, e.arm, e.action, e.object_id, e.opening) for e in evs
            ]
            parts.append(traj)
            q = traj.q[-1]
            state[options[arm].object_id] = options[arm].to_pose
            # The fingers stay at the grasp opening for the rest of the step.
            self.openings[arm] = options[arm].grasp.opening
        return concatenate(parts), events
