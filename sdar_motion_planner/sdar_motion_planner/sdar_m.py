"""SDAR-M (paper Alg. 2): pick the best candidate sub-task and plan its dual-arm motion.

For every candidate SDAR-T offers, each arm's options (grasp × target, buffers
sampled where needed) go through one batched IK call; options are ranked by an
estimated synchronised duration, pairs are checked for collisions at their key
configurations (SELECTBESTTASK), and the best pair is planned as six
synchronous phases — transit, descend, (close) lift, transfer, descend, (open)
retreat — each a 12-DoF path (direct, else OMPL) timed with Ruckig.
Fallbacks: ARMUNTANGLE (both arms first to their retract configurations, then
plan again), then sequential single-arm execution; then the next candidate.

The planner is split by concern, one mixin per module over :class:`PlannerState`:
:mod:`.scene_state` (the collision scene at a moment of a step, key configurations),
:mod:`.buffer_choice` (buffers), :mod:`.options` (option generation and selection),
:mod:`.fallbacks` (single-object candidates), :mod:`.phases` (motion); the data types
live in :mod:`.motion_types` and are re-exported here.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import operator
import time
from collections.abc import Mapping

import numpy as np
import numpy.typing as npt
from sdar_description.cell import Cell
from sdar_task_planner.accounting import candidate_key
from sdar_task_planner.arrangement import ObjectSpec, Pose2
from sdar_task_planner.sdar_t import ARMS, SubTask, TaskPlan

from .collision import CollisionScene
from .fallbacks import Fallbacks
from .grasps import direction_bit, finger_extent, sample_grasps
from .motion_types import (
    ArmOption,
    GripperEvent,
    Idle,
    Mode,
    MotionOptions,
    PassReason,
    Stage,
    StepResult,
    StepStatus,
)
from .phases import PhasePlanning
from .scene_state import PlannerState

__all__ = [
    "ArmOption",
    "GripperEvent",
    "Idle",
    "Mode",
    "MotionOptions",
    "MotionPlanner",
    "PassReason",
    "PlannerState",
    "Stage",
    "StepResult",
    "StepStatus",
]

_log = logging.getLogger(__name__)


class MotionPlanner(Fallbacks, PhasePlanning):
    """SDAR-M for one cell and one set of objects."""

    def __init__(
        self,
        cell: Cell,
        objects: Mapping[int, ObjectSpec],
        options: MotionOptions | None = None,
        seed: int = 0,
    ) -> None:
        """SDAR-M for ``objects``; ``seed`` seeds the buffer draws.

        Each step's draws are seeded from ``seed`` and the step itself (:meth:`_step_rngs`).
        """
        self.cell = cell
        self.objects = dict(objects)
        self.options = options or MotionOptions()
        self.seed = int(seed)
        self.rng, self.path_rng = self._step_rngs(None, {})
        self.spare_buffers = self._short_of_buffers = False  # see plan_step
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
        # Each grasp's closing direction as a bit of the grasp-room masks, and their OR.
        self._grasp_bits = {
            oid: [direction_bit(cell, objects[oid], g) for g in grasps]
            for oid, grasps in self._grasps.items()
        }
        self._grasp_directions = {
            oid: functools.reduce(operator.or_, bits, 0) for oid, bits in self._grasp_bits.items()
        }
        self.buffers = {}
        # Finger opening [m] each gripper was last left at (fully open at start-up).
        self.openings = {arm: cell.gripper.max_opening for arm in ARMS}

    def _attempts(
        self, task_plan: TaskPlan, current: Mapping[int, Pose2], goal: Mapping[int, Pose2]
    ) -> list[tuple[int, SubTask, bool]]:
        """The order candidates are tried in: ``(index, candidate, sequential allowed)``.

        First the candidates that keep the searched order's action count
        (``task_plan.keeping``): their pairs synchronously (ARMUNTANGLE allowed), then
        one arm after the other, then their single objects — a step more costs no
        action. Then the rest: synchronous over the first ``together_tries`` in all,
        and only then the fallbacks (sequential pairs, swaps placed one arm after the
        other, single-object steps) — they cost execution time, another candidate often
        does not.
        """
        candidates = list(task_plan.candidates)
        fallbacks = self.options.allow_fallbacks
        keeping = range(min(task_plan.keeping, len(candidates)))
        pairs = [i for i in keeping if len(candidates[i].object_ids) == 2]
        singles = [i for i in keeping if len(candidates[i].object_ids) != 2]
        order = [(i, False) for i in pairs]
        if fallbacks:
            order += [(i, True) for i in pairs]
        order += [(i, fallbacks) for i in singles]
        rest = range(len(keeping), len(candidates))
        order += [(i, False) for i in rest]
        if fallbacks:
            candidates += self._single_arm_candidates(candidates, current, goal)
            order += [(i, True) for i in range(len(keeping), len(candidates))]
        return [(i, candidates[i], seq) for i, seq in order]

    def _step_rngs(
        self, task_plan: TaskPlan | None, current: Mapping[int, Pose2]
    ) -> tuple[np.random.Generator, np.random.Generator]:
        """The step's random numbers (buffer draws; OMPL seeds): from the seed and the question.

        The same question gets the same answer whatever was planned before (a
        motion_planner_node serves many sessions; `sdar plan` and the node's Rearrange
        ask the same questions). The question is its discrete part: the objects and the
        candidates (and how many keep the searched order), not poses or joint values: a
        table seen with a micrometre of noise, or arms stopped a microradian from the
        plan, is asked with the same draws and answered with (nearly always) the same plan.
        """
        h = hashlib.blake2b(digest_size=16)
        h.update(repr(sorted(current)).encode())
        if task_plan is not None:
            h.update(repr([candidate_key(c) for c in task_plan.candidates]).encode())
            h.update(repr(task_plan.keeping).encode())
        key = int.from_bytes(h.digest())
        return tuple(np.random.default_rng([self.seed, key, k]) for k in (0, 1))

    # -- entry point ------------------------------------------------------------------------
    def plan_step(
        self,
        task_plan: TaskPlan,
        current: Mapping[int, Pose2],
        goal: Mapping[int, Pose2],
        q_start: npt.ArrayLike,
    ) -> StepResult:
        """Choose and plan one candidate of ``task_plan`` (both arms TO_START).

        When no candidate can be planned and some failed for want of a buffer (every
        buffer offered takes the fingers' room of each grasp free at the start), the step
        is planned once more with the rest of each draw offered too
        (:attr:`spare_buffers`; R40-s0 of scale failed at step 22 for want of it). Only
        then: a step that plans keeps its plan.

        Args:
            task_plan: SDAR-T's candidates, best first.
            current: poses of every object on the table.
            goal: goal poses (buffers avoid the goals of unfinished objects).
            q_start: current 12 joint positions [rad], left then right.
        """
        self.spare_buffers = self._short_of_buffers = False
        result = self._plan_step(task_plan, current, goal, q_start)
        if result.status is StepStatus.PLANNING_FAILED and self._short_of_buffers:
            self.spare_buffers = True
            try:
                again = self._plan_step(task_plan, current, goal, q_start)
            finally:
                self.spare_buffers = False
            again.plan_time_s += result.plan_time_s
            again.ik_time_s += result.ik_time_s
            again.motion_time_s += result.motion_time_s
            result = again
        return result

    def _plan_step(
        self,
        task_plan: TaskPlan,
        current: Mapping[int, Pose2],
        goal: Mapping[int, Pose2],
        q_start: npt.ArrayLike,
    ) -> StepResult:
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
        self.order = task_plan.order
        self.rng, self.path_rng = self._step_rngs(task_plan, current)
        self.buffers = {}
        self.keeping = frozenset(
            candidate_key(c) for c in task_plan.candidates[: task_plan.keeping]
        )
        self._scene_state(current, openings=self.openings)
        if self.scene.in_collision(q_start):
            pairs = self.scene.colliding_pairs(q_start)
            return StepResult(
                StepStatus.START_IN_COLLISION, f"start configuration in collision: {pairs[:3]}"
            )
        ik_time = motion_time = 0.0
        reasons = []
        fallbacks = self.options.allow_fallbacks
        together = (Mode.SYNCHRONOUS, Mode.UNTANGLED) if fallbacks else (Mode.SYNCHRONOUS,)
        tried: dict[int, list[dict[str, ArmOption]]] = {}  # pass-1 pairs that did not plan
        passed: dict[int, PassReason] = {}  # why each candidate failed first
        attempts = self._attempts(task_plan, current, goal)
        together_tries = 0  # candidates selected for synchronous motion so far
        for index, candidate, sequential in attempts:
            late = together_tries >= self.options.together_tries
            if not sequential and tried and fallbacks and late:
                continue  # on to the fallbacks: the others get all modes there
            if sequential and index in tried:
                pairs, modes = tried[index], (Mode.SEQUENTIAL,)
            else:
                t0 = time.perf_counter()
                together_tries += not sequential
                pairs, code, why = self._select(
                    candidate, current, goal, q_start, allow_sequential=sequential
                )
                ik_time += time.perf_counter() - t0
                modes = (*together, Mode.SEQUENTIAL) if sequential else together
                if not pairs:
                    assert code is not None
                    passed.setdefault(index, code)
                    if sequential or not fallbacks:
                        reasons.append((code, f"candidate {index} {candidate.object_ids}: {why}"))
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
                    result.passed = {i: r for i, r in sorted(passed.items()) if i < index}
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
            passed.setdefault(index, PassReason.NO_SYNCHRONOUS_PAIR)
            reasons.append(
                (None, f"candidate {index} {candidate.object_ids}: motion planning failed")
            )
        _log.debug("no candidate could be planned: %s", reasons)
        self._short_of_buffers = any(code is PassReason.NO_BUFFER for code, _ in reasons)
        status = (
            StepStatus.NO_FEASIBLE_GRASP
            if all(code not in (None, PassReason.NO_BUFFER) for code, _ in reasons)
            else StepStatus.PLANNING_FAILED
        )
        return StepResult(
            status,
            "; ".join(why for _, why in reasons[:4]),
            passed=passed,
            ik_time_s=ik_time,
            motion_time_s=motion_time,
            plan_time_s=time.perf_counter() - t_all,
        )
