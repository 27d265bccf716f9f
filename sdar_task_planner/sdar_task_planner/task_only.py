"""The symbolic whole-plan driver: SDAR-T applied until every object is at its goal.

Each step takes the first candidate that can be realised symbolically (a free
buffer exists where one is needed), assuming its motion succeeds. Used by
``sdar plan --task-only``, by the tests and by the task-planning benchmark.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from sdar_description.tabletop import TabletopLimits

from .arrangement import Instance, ObjectSpec, Pose2
from .bounds import PlanBounds
from .buffers import sample_buffers
from .grasp_constraints import GraspRoom, buffer_interference, buffer_keeps_room
from .plan_format import Move, PlanStep
from .sdar_t import ARMS, ArmAction, SubTask, TaskPlan, TaskPlannerOptions
from .session import SUCCESS, Accept, StepOutcome, plan_only


@dataclass(slots=True)
class TaskOnlyResult:
    """Outcome of symbolic planning."""

    success: bool
    status: str
    message: str
    steps: list[PlanStep]
    bounds: PlanBounds
    final: dict[int, Pose2]
    plan_time_s: float
    step_times_s: list[float] = field(default_factory=list)

    @property
    def actions(self) -> int:
        """Pick-and-place actions over both arms."""
        return sum(len(s.moves) for s in self.steps)

    @property
    def buffer_moves(self) -> int:
        """Actions that put an object into a buffer."""
        return sum(m.to_buffer for s in self.steps for m in s.moves)


def realise_candidate(
    candidate: SubTask,
    *,
    objects: Mapping[int, ObjectSpec],
    current: Mapping[int, Pose2],
    goal: Mapping[int, Pose2],
    limits: TabletopLimits,
    rng: np.random.Generator,
    room: GraspRoom | None = None,
    buffer_count: int = 16,
) -> list[Move] | None:
    """Destinations for a candidate's objects, buffers sampled; None if no buffer fits.

    With ``room``, a buffer must leave every grasp room intact
    (:func:`.grasp_constraints.buffer_keeps_room`); of ``buffer_count`` sampled poses
    that do, the one in fewest objects' grasp room (ties: the nearest) is taken.
    """
    lifted = set(candidate.object_ids)
    remaining_on_table = {i: p for i, p in current.items() if i not in lifted}
    planned: list[tuple[ObjectSpec, Pose2]] = []
    tasks = [(arm, candidate.arm(arm)) for arm in ARMS]
    # Goal placements first: buffers must then keep clear of them.
    tasks.sort(key=lambda t: t[1].to_buffer)
    moves: list[Move] = []
    for arm, task in tasks:
        if task.action is not ArmAction.PICK_AND_PLACE or task.object_id is None:
            continue
        oid = task.object_id
        if task.to_buffer:
            avoid = {
                j: goal[j]
                for j in goal
                if j != oid and not current[j].close_to(goal[j], position_tol=1e-6, angle_tol=1e-6)
            }
            found = sample_buffers(
                objects[oid],
                objects=objects,
                occupied=remaining_on_table,
                avoid_goals=avoid,
                limits=limits,
                near=(goal[oid].x, goal[oid].y),
                rng=rng,
                extra_occupied=tuple(planned),
                count=buffer_count if room is not None else 1,
            )
            if room is not None:
                after = {**remaining_on_table, **{m.object_id: m.to_pose for m in moves}}
                done = [
                    j
                    for j, p in after.items()
                    if p.close_to(goal[j], position_tol=1e-6, angle_tol=1e-6)
                ]
                found = [
                    p
                    for p in found
                    if buffer_keeps_room(room, objects, oid, p, table=after, goal=goal, done=done)
                ]
                found.sort(
                    key=lambda p: buffer_interference(
                        room, objects, oid, p, table=after, goal=goal, done=done
                    )
                )
            if not found:
                return None
            target = found[0]
        else:
            target = goal[oid]
        planned.append((objects[oid], target))
        moves.append(Move(arm, oid, current[oid], target, task.to_buffer))
    moves.sort(key=lambda m: ARMS.index(m.arm))
    return moves


@dataclass
class SymbolicMotion:
    """The session's motion layer for task-only planning: buffers sampled, motion assumed.

    It takes the first candidate that can be realised (a free buffer where one is
    needed) and that the session accepts as progress; failing that, the first realised.
    """

    limits: TabletopLimits
    rng: np.random.Generator
    room: GraspRoom | None = None
    objects: Mapping[int, ObjectSpec] = field(default_factory=dict)

    async def plan(
        self,
        task_plan: TaskPlan,
        current: Mapping[int, Pose2],
        goal: Mapping[int, Pose2],
        q: list[float],
        *,
        accept: Accept,
        index: int = 0,
    ) -> StepOutcome:
        """One symbolic step from SDAR-T's candidates."""
        t0 = time.perf_counter()
        first = None
        for candidate in task_plan.candidates:
            moves = realise_candidate(
                candidate,
                objects=self.objects,
                current=current,
                goal=goal,
                limits=self.limits,
                rng=self.rng,
                room=self.room,
            )
            if moves is None:
                continue
            step = PlanStep(0, "symbolic", moves, kind=candidate.kind.name.lower())
            outcome = StepOutcome(SUCCESS, step=step, final_q=q)
            step.plan_time_s = time.perf_counter() - t0
            if accept(outcome) is None:
                return outcome
            first = first or outcome
        if first is not None:
            return first
        return StepOutcome("PLANNING_FAILED", "no free buffer for any candidate")

    def taken(self, outcome: StepOutcome) -> None:
        """Nothing to carry over: the arms and grippers are not modelled."""


def plan_task_only(
    instance: Instance,
    limits: TabletopLimits,
    *,
    options: TaskPlannerOptions | None = None,
    rng: np.random.Generator | None = None,
    max_steps: int | None = None,
) -> TaskOnlyResult:
    """Plan every step of an instance symbolically with SDAR-T (one Rearrange session)."""
    options = options or TaskPlannerOptions()
    motion = SymbolicMotion(
        limits,
        rng if rng is not None else np.random.default_rng(0),
        options.grasp_room,
        instance.objects,
    )
    result = plan_only(instance, options, motion, q_start=[0.0] * 12, max_steps=max_steps)
    return TaskOnlyResult(
        result.success,
        result.status,
        result.message,
        result.steps,
        result.bounds,
        result.final,
        result.metrics["wall_time_s"],
        result.step_times_s,
    )
