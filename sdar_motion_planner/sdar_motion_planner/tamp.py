"""Full task and motion planning without ROS (``sdar plan``, the benchmarks).

SDAR-T and SDAR-M in one :class:`~sdar_task_planner.session.RearrangeSession`, the
world being the planner's own model.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sdar_description.cell import Cell
from sdar_task_planner.accounting import ADDED_SINGLE_ARM, candidate_key
from sdar_task_planner.arrangement import Instance, Pose2
from sdar_task_planner.grasp_constraints import GraspRoom
from sdar_task_planner.plan_format import Move, PlanStep, plan_document
from sdar_task_planner.sdar_t import TaskPlan, TaskPlannerOptions
from sdar_task_planner.session import (
    SUCCESS,
    Accept,
    NextStep,
    StepOutcome,
    first_accepted,
    plan_only,
)

from .sdar_m import MotionOptions, MotionPlanner, StepResult, StepStatus


@dataclass
class TampResult:
    """A whole plan: steps with trajectories, metrics, and the document to write."""

    success: bool
    status: str
    message: str
    steps: list[PlanStep] = field(default_factory=list)
    metrics: dict[str, Any] = field(default_factory=dict)
    step_times_s: list[float] = field(default_factory=list)
    final: dict[int, Pose2] = field(default_factory=dict)

    def document(self, instance: Instance, cell: Cell) -> dict[str, Any]:
        """The ``sdar-plan/1`` document."""
        return plan_document(
            instance_name=instance.name,
            success=self.success,
            status=self.status,
            message=self.message,
            cell=cell.summary(),
            joint_names=cell.joint_names(),
            metrics=self.metrics,
            steps=self.steps,
        )


def _step_record(index: int, result: StepResult) -> PlanStep:
    moves = [
        Move(arm, o.object_id, o.from_pose, o.to_pose, o.to_buffer, o.grasp.describe(o.from_pose))
        for arm, o in sorted(result.options.items())
    ]
    traj = result.trajectory
    assert traj is not None and result.mode is not None and result.sub_task is not None
    extra = {
        "trajectory": {
            "t": np.round(traj.t, 6).tolist(),
            "q": np.round(traj.q, 7).tolist(),
            "qd": np.round(traj.qd, 7).tolist(),
            "qdd": np.round(traj.qdd, 6).tolist(),
        },
        "gripper_events": [
            {
                "t": round(e.t, 6),
                "arm": e.arm,
                "action": e.action,
                "object": e.object_id,
                "opening": round(e.opening, 6),
            }
            for e in result.gripper_events
        ],
        "ik_time_s": round(result.ik_time_s, 6),
        "motion_time_s": round(result.motion_time_s, 6),
        "candidate": result.candidate_index,
    }
    return PlanStep(
        index=index,
        mode=result.mode.value,
        moves=moves,
        plan_time_s=result.plan_time_s,
        kind=result.sub_task.kind.name.lower(),
        extra=extra,
    )


class SdarM:
    """SDAR-M in-process as the session's motion layer."""

    def __init__(self, planner: MotionPlanner) -> None:
        self.planner = planner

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
        """Choose and plan one of SDAR-T's candidates (or a fallback).

        A planned candidate the session would refuse (``accept`` gives a reason: it
        repeats an arrangement or moves an object buffer to buffer without progress)
        is dropped and the rest are planned again (:func:`first_accepted`); when every
        one is refused, the first refused step is returned and the session makes room.
        The finger openings SDAR-M keeps are those of the steps the session took.
        """

        async def once(plan: TaskPlan) -> StepOutcome:
            openings = dict(self.planner.openings)
            outcome = self._plan_once(plan, current, goal, q)
            outcome.grippers = dict(self.planner.openings)  # a planned step sets them
            self.planner.openings = openings
            return outcome

        return await first_accepted(once, task_plan, accept)

    def taken(self, outcome: StepOutcome) -> None:
        """The next step starts with the fingers where this one left them."""
        if outcome.grippers is not None:
            self.planner.openings = dict(outcome.grippers)

    def _plan_once(
        self,
        task_plan: TaskPlan,
        current: Mapping[int, Pose2],
        goal: Mapping[int, Pose2],
        q: list[float],
    ) -> StepOutcome:
        result = self.planner.plan_step(task_plan, current, goal, np.asarray(q, dtype=float))
        cands = task_plan.candidates
        passed = {
            candidate_key(cands[i]): why.value for i, why in result.passed.items() if i < len(cands)
        }
        if result.status is not StepStatus.SUCCESS:
            return StepOutcome(
                result.status.name,
                result.message,
                ik_time_s=result.ik_time_s,
                motion_time_s=result.motion_time_s,
                passed=passed,
            )
        # Candidates past SDAR-T's are SDAR-M's single-object fallbacks.
        added = ADDED_SINGLE_ARM if result.candidate_index >= len(task_plan.candidates) else None
        return StepOutcome(
            SUCCESS,
            step=_step_record(0, result),
            final_q=[float(v) for v in result.final_q],
            ik_time_s=result.ik_time_s,
            motion_time_s=result.motion_time_s,
            added=added,
            passed=passed,
            payload=result,
            candidate=result.candidate_index,
        )


def plan_instance(
    instance: Instance,
    cell: Cell,
    *,
    task_options: TaskPlannerOptions | None = None,
    motion_options: MotionOptions | None = None,
    seed: int = 0,
    progress: Callable[[PlanStep], None] | None = None,
    max_steps: int | None = None,
    next_step: NextStep | None = None,
) -> TampResult:
    """Plan an instance end to end in one Rearrange session; the arms start at home.

    ``next_step(objects, current, goal, task_options)`` is the task planner; default
    SDAR-T (the evaluation passes the baseline task planner here).
    """
    task_options = task_options or TaskPlannerOptions(
        margin=cell.tabletop.clearance, grasp_room=GraspRoom(cell)
    )
    planner = MotionPlanner(cell, instance.objects, motion_options, seed=seed)
    result = plan_only(
        instance,
        task_options,
        SdarM(planner),
        q_start=[float(v) for v in cell.home_q],
        max_steps=max_steps,
        next_step=next_step,
        on_step=progress,
    )
    return TampResult(
        result.success,
        result.status,
        result.message,
        result.steps,
        result.metrics,
        result.step_times_s,
        result.final,
    )
