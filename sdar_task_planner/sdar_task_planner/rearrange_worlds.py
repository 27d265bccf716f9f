"""The Rearrange action's parts that talk to the other nodes.

:class:`PlanMotionService` is the session's motion layer (``/sdar/plan_motion``);
:class:`ExecutedWorld` is EXECUTE's world (each step through ``/sdar/execute_motion``,
the table observed on ``/sdar/objects``); :func:`run_motion` sends one motion to the
shim and watches it; :func:`rearrange_metrics` fills the result's metrics.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from sensor_msgs.msg import JointState

from sdar_interfaces.action import ExecuteDualArmMotion, Rearrange
from sdar_interfaces.msg import ArmState, PlanMetrics
from sdar_interfaces.srv import PlanMotion

from .accounting import ADDED_SINGLE_ARM, candidate_key
from .arrangement import Shape
from .conversions import arrangement_from_msg, arrangement_to_msg, sub_task_to_msg, task_plan_to_msg
from .feasibility import InfeasibleError, check_arrangement
from .observation import reconcile
from .rearrange_records import seconds, step_from_motion
from .sdar_t import ARMS
from .session import SUCCESS, StepOutcome, Stop, first_accepted

if TYPE_CHECKING:
    from .rearrange_action import RearrangeAction

STATUS_NAMES = {
    Rearrange.Result.SUCCEEDED: "SUCCEEDED",
    Rearrange.Result.INVALID_GOAL: "INVALID_GOAL",
    Rearrange.Result.PLANNING_FAILED: "PLANNING_FAILED",
    Rearrange.Result.EXECUTION_FAILED: "EXECUTION_FAILED",
    Rearrange.Result.CANCELED: "CANCELED",
    Rearrange.Result.SERVICE_UNAVAILABLE: "SERVICE_UNAVAILABLE",
    Rearrange.Result.OBSERVATION_FAILED: "OBSERVATION_FAILED",
    Rearrange.Result.STEP_LIMIT: "STEP_LIMIT",
    Rearrange.Result.BUSY: "BUSY",
    Rearrange.Result.FILE_ERROR: "FILE_ERROR",
    Rearrange.Result.INFEASIBLE: "INFEASIBLE",
}
STATUS_CODES = {name: code for code, name in STATUS_NAMES.items()}


async def run_motion(action: RearrangeAction, goal_handle, motion, index: int) -> tuple[int, str]:
    """Execute one step's motion through /sdar/execute_motion.

    Returns (Rearrange status, message). A shim that stops answering (no feedback
    for ``execution_silence`` seconds) fails the goal instead of hanging it.
    """
    if not action.executor_client.wait_for_server(timeout_sec=0.0):
        deadline = time.monotonic() + action.service_timeout
        while not action.executor_client.server_is_ready():
            if time.monotonic() > deadline:
                return (
                    Rearrange.Result.SERVICE_UNAVAILABLE,
                    f"step {index}: no /sdar/execute_motion action server within "
                    f"{action.service_timeout:.0f} s (is ur_driver_shim_node running?)",
                )
            await action._sleep(0.1)
    heard = [time.monotonic()]

    def on_feedback(_msg) -> None:
        heard[0] = time.monotonic()

    sent = action.executor_client.send_goal_async(
        ExecuteDualArmMotion.Goal(motion=motion), feedback_callback=on_feedback
    )
    while not sent.done():
        if time.monotonic() - heard[0] > action.execution_silence:
            return (
                Rearrange.Result.SERVICE_UNAVAILABLE,
                f"step {index}: /sdar/execute_motion did not accept the motion",
            )
        await action._sleep(0.02)
    handle = sent.result()
    if not handle.accepted:
        return Rearrange.Result.EXECUTION_FAILED, f"step {index}: the shim refused the motion"
    result = handle.get_result_async()
    canceling = False
    while not result.done():
        if goal_handle.is_cancel_requested and not canceling:
            handle.cancel_goal_async()
            canceling = True
            heard[0] = time.monotonic()
        if time.monotonic() - heard[0] > action.execution_silence:
            return (
                Rearrange.Result.EXECUTION_FAILED,
                f"step {index}: /sdar/execute_motion went silent for "
                f"{action.execution_silence:.0f} s (did ur_driver_shim_node stop?)",
            )
        await action._sleep(0.02)
    outcome = result.result().result
    if outcome.error_code == ExecuteDualArmMotion.Result.SUCCESSFUL:
        return Rearrange.Result.SUCCEEDED, ""
    if canceling or outcome.error_code == ExecuteDualArmMotion.Result.CANCELED:
        return Rearrange.Result.CANCELED, f"canceled during the execution of step {index}"
    return (
        Rearrange.Result.EXECUTION_FAILED,
        f"step {index}: execution failed ({outcome.error_code}): {outcome.error_string}",
    )


def rearrange_metrics(metrics: dict, bounds, *, steps: int) -> PlanMetrics:
    """The Rearrange result's metrics from a session's (or asynchronous run's) metrics."""
    result_metrics = Rearrange.Result().metrics
    result_metrics.actions = metrics["actions"]
    result_metrics.action_lower_bound = bounds.action_lower_bound
    result_metrics.single_arm_actions = bounds.single_arm_actions
    result_metrics.single_arm_actions_exact = bounds.mfvs_exact
    # Dual-arm steps planned (an asynchronous plan runs them in fewer blocks).
    result_metrics.steps = int(metrics.get("steps", steps))
    result_metrics.step_lower_bound = bounds.step_lower_bound
    result_metrics.makespan_s = float(metrics["makespan_s"])
    result_metrics.plan_time_s = float(metrics["plan_time_s"])
    result_metrics.ik_time_s = float(metrics["ik_time_s"])
    result_metrics.motion_time_s = float(metrics["motion_time_s"])
    result_metrics.execution_time_s = float(metrics["execution_time_s"])
    result_metrics.synchronous_steps = metrics["modes"].get("synchronous", 0)
    result_metrics.untangled_steps = metrics["modes"].get("untangled", 0)
    result_metrics.sequential_steps = metrics["modes"].get("sequential", 0)
    searched = metrics["searched_actions"]
    result_metrics.searched_actions = -1 if searched is None else int(searched)
    result_metrics.added_reasons = list(metrics["added_actions"])
    result_metrics.added_actions = [int(v) for v in metrics["added_actions"].values()]
    return result_metrics


class PlanMotionService:
    """The session's motion layer: ``/sdar/plan_motion`` in the motion planner node."""

    def __init__(self, action: RearrangeAction, goal_handle, objects, allow_fallbacks: bool):
        self.action, self.goal_handle = action, goal_handle
        self.objects, self.allow_fallbacks = objects, allow_fallbacks
        self.index = self.remaining = 0  # of the step being planned (feedback)
        # Both finger joints [m] the next step starts from, sent with the arm joints so
        # that a step's answer never depends on the fingers the node's previous request
        # left: open at first (as `sdar plan` starts), then where the last step the
        # session took left them, or as observed on /joint_states when the arms run.
        self.fingers = [0.0, 0.0]

    def observed_fingers(self, fingers: list[float] | None) -> None:
        """The grippers as /joint_states reports them (None: not reported, keep the plan's)."""
        if fingers is not None:
            self.fingers = list(fingers)

    def taken(self, outcome: StepOutcome) -> None:
        """The session takes the step: the next one starts with its fingers."""
        if outcome.grippers is not None:
            self.fingers = list(outcome.grippers)

    def _planned_fingers(self, motion) -> list[float]:
        """The finger joints after a planned step: each gripper's last event's opening."""
        last = {}
        for event in sorted(motion.gripper_events, key=lambda e: seconds(e.time_from_start)):
            last[event.arm] = event.opening
        return [
            0.5 * (self.action.max_opening - last[arm]) if arm in last else travel
            for arm, travel in zip(ARMS, self.fingers, strict=True)
        ]

    async def plan(self, task_plan, current, goal, q, *, accept, index=0) -> StepOutcome:
        """One step planned by SDAR-M over DDS (feedback: MOTION_PLANNING).

        A planned candidate the session would refuse is dropped and the rest are asked
        for again, as `sdar plan` does (:func:`~.session.first_accepted`).
        """
        self.index = index
        self.remaining = remaining = len(task_plan.graph.nodes) if task_plan.graph else 0
        self.goal_handle.publish_feedback(
            Rearrange.Feedback(
                step_index=self.index,
                phase=Rearrange.Feedback.MOTION_PLANNING,
                current_sub_task=sub_task_to_msg(task_plan.candidates[0]),
                objects_remaining=remaining,
                message=f"{len(task_plan.candidates)} candidate(s)",
            )
        )
        return await first_accepted(
            lambda plan: self._plan_once(plan, current, goal, q), task_plan, accept
        )

    async def _plan_once(self, task_plan, current, goal, q) -> StepOutcome:
        request = PlanMotion.Request(
            task_plan=task_plan_to_msg(task_plan),
            current=arrangement_to_msg(self.objects, current),
            goal=arrangement_to_msg(self.objects, goal),
            left_state=ArmState(arm="left", object_id=-1),
            right_state=ArmState(arm="right", object_id=-1),
            joint_state=JointState(
                name=[*self.action.joint_names, *self.action.finger_names],
                position=[*q, *self.fingers],
            ),
            allow_fallbacks=self.allow_fallbacks,
        )
        response = await self.action._call(request)
        if response is None:
            return StepOutcome(
                "SERVICE_UNAVAILABLE",
                f"/sdar/plan_motion did not answer within {self.action.service_timeout:.0f} s, "
                "twice (is motion_planner_node running?)",
            )
        passed = {
            candidate_key(c): why
            for c, why in zip(task_plan.candidates, response.passed_over, strict=False)
            if why
        }
        if response.status != PlanMotion.Response.SUCCESS:
            return StepOutcome(
                "PLANNING_FAILED",
                response.message,
                ik_time_s=response.ik_time_s,
                motion_time_s=response.motion_time_s,
                passed=passed,
            )
        step = step_from_motion(self.index, response.motion, response.plan_time_s)
        moved = {m.object_id for m in step.moves}
        planned = any(moved == set(c.object_ids) for c in task_plan.candidates)
        return StepOutcome(
            SUCCESS,
            step=step,
            final_q=list(response.motion.trajectory.points[-1].positions),
            ik_time_s=response.ik_time_s,
            motion_time_s=response.motion_time_s,
            added=None if planned else ADDED_SINGLE_ARM,
            passed=passed,
            payload=response,
            candidate=response.chosen_candidate,
            grippers=self._planned_fingers(response.motion),
        )


class ExecutedWorld:
    """EXECUTE: steps run through ``/sdar/execute_motion``, the table seen on /sdar/objects."""

    def __init__(self, action: RearrangeAction, goal_handle, objects, target, motion) -> None:
        self.action, self.goal_handle, self.motion = action, goal_handle, motion
        self.objects, self.target = objects, target
        self.replanned: list[str] = []
        self.execution_time_s = 0.0
        self.last_observed: dict | None = None

    def cancelled(self) -> bool:
        """A cancel request stops the session before its next step."""
        return bool(self.goal_handle.is_cancel_requested)

    async def joints(self, planned: list[float]) -> list[float] | Stop:
        """The measured arm joints (the plan's, when they are within the joint tolerance)."""
        measured = await self.action._measured_q(planned)
        if measured is None:
            return Stop("OBSERVATION_FAILED", f"no /joint_states for {self.action.joint_names}")
        self.motion.observed_fingers(self.action._measured_fingers())
        return measured

    def _feedback(self, outcome: StepOutcome, index: int, phase: int, message: str) -> None:
        response = outcome.payload
        self.goal_handle.publish_feedback(
            Rearrange.Feedback(
                step_index=index,
                phase=phase,
                current_sub_task=response.motion.sub_task,
                objects_remaining=self.motion.remaining,
                message=message,
            )
        )

    async def execute(self, outcome: StepOutcome, index: int) -> Stop | None:
        """Send the step's motion to the shim and wait for its result."""
        assert outcome.step is not None
        self._feedback(
            outcome, index, Rearrange.Feedback.EXECUTING, f"executing {outcome.step.mode} step"
        )
        t_exec = time.perf_counter()
        status, message = await run_motion(
            self.action, self.goal_handle, outcome.payload.motion, index
        )
        elapsed = time.perf_counter() - t_exec
        self.execution_time_s += elapsed
        outcome.step.extra["execution"] = {"wall_time_s": round(elapsed, 3)}
        if status != Rearrange.Result.SUCCEEDED:
            return Stop(STATUS_NAMES[status], message)
        return None

    async def observe(self, outcome: StepOutcome, planned, index: int):
        """The table after the step: drift within tolerance counts as where the plan put it."""
        assert outcome.step is not None
        self._feedback(outcome, index, Rearrange.Feedback.OBSERVING, "observing the table")
        try:
            found, observed = await observe_table(self.action, self.objects, planned, self.target)
        except (ValueError, InfeasibleError) as err:
            return Stop("OBSERVATION_FAILED", f"after step {index}: {err}")
        self.last_observed = observed
        outcome.step.extra["execution"]["observed_error_mm"] = observed_error_mm(found)
        if found.moved:
            note = f"after step {index}: " + "; ".join(found.moved.values())
            self.replanned.append(note)
            outcome.step.extra["execution"]["replanned"] = list(found.moved.values())
            self.action.node.get_logger().warning(f"{note}: re-planning from the table")
        return found.poses


async def observe_table(action: RearrangeAction, objects, planned, target):
    """The next arrangement on /sdar/objects after the arms stopped, reconciled with ``planned``.

    Returns (reconciled, observed poses). Raises ValueError (nothing seen, a bad message)
    or InfeasibleError (an impossible table).
    """
    seen = await action._observe(action.joint_stamp + action.observe_settle)
    if seen is None:
        raise ValueError("no arrangement on /sdar/objects")
    _, observed = arrangement_from_msg(seen, name="observed")
    found = reconcile(
        planned,
        observed,
        target,
        position_tol=action.exec_pos_tol,
        angle_tol=action.exec_angle_tol,
        symmetric=[i for i, o in objects.items() if o.shape is Shape.CYLINDER],
    )
    check_arrangement(objects, found.poses, action.limits, name="observed")
    return found, observed


def observed_error_mm(found) -> dict[str, float]:
    """Each object's observed distance from its planned pose [mm], for the plan file."""
    return {str(i): round(e[0] * 1000, 1) for i, e in sorted(found.errors.items())}
