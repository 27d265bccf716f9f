"""The ``/sdar/rearrange`` action (plan-only mode): SDAR-T in-process → ``/sdar/plan_motion``.

Each step: SDAR-T proposes candidates, the motion planner picks and plans one,
the world model advances to the arrangement it reports, and the next step
starts from the last trajectory point. Feedback per step, cancel between
steps, and the whole plan written as ``sdar-plan/1``.
"""

from __future__ import annotations

import time
from pathlib import Path

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState

from sdar_interfaces.action import Rearrange
from sdar_interfaces.msg import ArmState, Arrangement
from sdar_interfaces.srv import PlanMotion

from .bounds import compute_bounds
from .conversions import (
    arrangement_from_msg,
    arrangement_to_msg,
    problem_from_msgs,
    sub_task_to_msg,
    task_plan_to_msg,
)
from .dependency_graph import build_dependency_graph
from .feasibility import InfeasibleError, check_arrangement, check_objects
from .plan_format import plan_document, write_plan
from .rearrange_records import step_from_motion
from .sdar_t import ArmState as CoreArmState
from .sdar_t import TaskPlannerOptions, plan_next_step
from .tabletop import TabletopLimits, cell_summary, joint_names

_STATUS_NAMES = {
    Rearrange.Result.SUCCEEDED: "SUCCEEDED",
    Rearrange.Result.INVALID_GOAL: "INVALID_GOAL",
    Rearrange.Result.PLANNING_FAILED: "PLANNING_FAILED",
    Rearrange.Result.EXECUTION_FAILED: "EXECUTION_FAILED",
    Rearrange.Result.CANCELED: "CANCELED",
    Rearrange.Result.SERVICE_UNAVAILABLE: "SERVICE_UNAVAILABLE",
    Rearrange.Result.OBSERVATION_FAILED: "OBSERVATION_FAILED",
    Rearrange.Result.STEP_LIMIT: "STEP_LIMIT",
}


class RearrangeAction:
    """Action server for Rearrange, owned by the task planner node."""

    def __init__(
        self,
        node: Node,
        *,
        limits: TabletopLimits,
        options: TaskPlannerOptions,
        cell: dict,
        output_dir: Path,
        service_timeout: float,
        observe_timeout: float,
        max_steps: int,
    ) -> None:
        self.node = node
        self.limits, self.options, self.cell = limits, options, cell
        self.output_dir, self.max_steps = output_dir, max_steps
        self.service_timeout, self.observe_timeout = service_timeout, observe_timeout
        self.joint_names = joint_names(cell)
        home = list(cell["arms"]["home"])
        self.home = home + home
        group = ReentrantCallbackGroup()
        self.client = node.create_client(PlanMotion, "/sdar/plan_motion", callback_group=group)
        self.latest_objects: Arrangement | None = None
        node.create_subscription(
            Arrangement, "/sdar/objects", self._on_objects, 10, callback_group=group
        )
        self.server = ActionServer(
            node,
            Rearrange,
            "/sdar/rearrange",
            self._execute,
            goal_callback=lambda _: GoalResponse.ACCEPT,
            cancel_callback=lambda _: CancelResponse.ACCEPT,
            callback_group=group,
        )

    def _on_objects(self, msg: Arrangement) -> None:
        self.latest_objects = msg

    async def _sleep(self, seconds: float) -> None:
        future = Future()
        timer = self.node.create_timer(seconds, lambda: future.done() or future.set_result(True))
        try:
            await future
        finally:
            self.node.destroy_timer(timer)

    async def _call(self, request: PlanMotion.Request) -> PlanMotion.Response | None:
        """Call /sdar/plan_motion; None when it is not up or does not answer in time.

        A request that goes unanswered is sent once more: right after a motion planner
        restart, the old server's discovery entry can make the service look ready before
        the new one has matched, and that first request is lost. Planning is idempotent.
        """
        for _attempt in range(2):
            deadline = time.monotonic() + self.service_timeout
            while not self.client.service_is_ready():
                if time.monotonic() > deadline:
                    return None
                await self._sleep(0.1)
            response = await self._call_once(request)
            if response is not None:
                return response
        return None

    async def _call_once(self, request: PlanMotion.Request) -> PlanMotion.Response | None:
        future = self.client.call_async(request)

        def expire() -> None:
            if not future.done():
                self.client.remove_pending_request(future)
                future.set_result(None)

        timer = self.node.create_timer(self.service_timeout, expire)
        try:
            return await future
        finally:
            self.node.destroy_timer(timer)

    def _result(self, goal_handle, status: int, message: str, **fields) -> Rearrange.Result:
        result = Rearrange.Result(status=status, message=message, **fields)
        if status == Rearrange.Result.SUCCEEDED:
            goal_handle.succeed()
        elif status == Rearrange.Result.CANCELED:
            goal_handle.canceled()
        else:
            goal_handle.abort()
            self.node.get_logger().warning(f"rearrange failed: {message}")
        return result

    async def _execute(self, goal_handle) -> Rearrange.Result:
        goal = goal_handle.request
        if goal.mode == Rearrange.Goal.EXECUTE:
            return self._result(
                goal_handle,
                Rearrange.Result.INVALID_GOAL,
                "mode EXECUTE needs the UR driver shim, which is not in this build; use PLAN_ONLY",
            )
        start = goal.start
        if not start.objects:
            deadline = time.monotonic() + self.observe_timeout
            while self.latest_objects is None:
                if time.monotonic() > deadline:
                    return self._result(
                        goal_handle,
                        Rearrange.Result.OBSERVATION_FAILED,
                        f"no arrangement on /sdar/objects within "
                        f"{self.observe_timeout:.0f} s and no start given",
                    )
                await self._sleep(0.1)
            start = self.latest_objects
        try:
            objects, current, target = problem_from_msgs(start, goal.goal)
            check_objects(objects.values(), self.limits)
            check_arrangement(objects, current, self.limits, name="start")
            check_arrangement(objects, target, self.limits, name="goal")
        except (ValueError, InfeasibleError) as err:
            return self._result(goal_handle, Rearrange.Result.INVALID_GOAL, str(err))
        bounds = compute_bounds(
            build_dependency_graph(objects, current, target, margin=self.options.margin)
        )
        q = list(self.home)
        steps, plan_times = [], []
        ik = motion = 0.0
        max_steps = goal.max_steps or self.max_steps
        t_all = time.perf_counter()
        status, message = Rearrange.Result.STEP_LIMIT, f"no solution within {max_steps} steps"
        for index in range(max_steps):
            if goal_handle.is_cancel_requested:
                status, message = Rearrange.Result.CANCELED, f"canceled before step {index}"
                break
            task_plan = plan_next_step(
                objects, current, target, CoreArmState(), CoreArmState(), self.options
            )
            remaining = len(task_plan.graph.nodes) if task_plan.graph else 0
            if task_plan.done:
                status, message = Rearrange.Result.SUCCEEDED, ""
                break
            feedback = Rearrange.Feedback(
                step_index=index,
                phase=Rearrange.Feedback.MOTION_PLANNING,
                current_sub_task=sub_task_to_msg(task_plan.candidates[0]),
                objects_remaining=remaining,
                message=f"{len(task_plan.candidates)} candidate(s)",
            )
            goal_handle.publish_feedback(feedback)
            request = PlanMotion.Request(
                task_plan=task_plan_to_msg(task_plan),
                current=arrangement_to_msg(objects, current),
                goal=arrangement_to_msg(objects, target),
                left_state=ArmState(arm="left", object_id=-1),
                right_state=ArmState(arm="right", object_id=-1),
                joint_state=JointState(name=self.joint_names, position=q),
                allow_fallbacks=goal.allow_fallbacks,
            )
            response = await self._call(request)
            if response is None:
                status = Rearrange.Result.SERVICE_UNAVAILABLE
                message = (
                    f"step {index}: /sdar/plan_motion did not answer within "
                    f"{self.service_timeout:.0f} s, twice (is motion_planner_node running?)"
                )
                break
            if response.status != PlanMotion.Response.SUCCESS:
                status = Rearrange.Result.PLANNING_FAILED
                message = f"step {index}: {response.message}"
                break
            ik += response.ik_time_s
            motion += response.motion_time_s
            plan_times.append(response.plan_time_s)
            steps.append(step_from_motion(index, response.motion, response.plan_time_s))
            _, current = arrangement_from_msg(response.arrangement_after, name="arrangement_after")
            q = list(response.motion.trajectory.points[-1].positions)
        metrics = {
            "actions": sum(len(s.moves) for s in steps),
            "action_lower_bound": bounds.action_lower_bound,
            "single_arm_actions": bounds.single_arm_actions,
            "steps": len(steps),
            "step_lower_bound": bounds.step_lower_bound,
            "makespan_s": sum(s.extra["trajectory"]["t"][-1] for s in steps),
            "plan_time_s": time.perf_counter() - t_all,
            "ik_time_s": ik,
            "motion_time_s": motion,
            "step_plan_times_s": plan_times,
            "modes": {
                m: sum(s.mode == m for s in steps)
                for m in ("synchronous", "untangled", "sequential")
            },
        }
        success = status == Rearrange.Result.SUCCEEDED
        path = (
            Path(goal.plan_file)
            if goal.plan_file
            else self.output_dir / f"rearrange-{int(time.time())}.json"
        )
        write_plan(
            plan_document(
                instance_name=path.stem,
                success=success,
                status=_STATUS_NAMES[status],
                message=message,
                cell=cell_summary(self.cell),
                joint_names=self.joint_names,
                metrics=metrics,
                steps=steps,
            ),
            path,
        )
        result_metrics = Rearrange.Result().metrics
        result_metrics.actions = metrics["actions"]
        result_metrics.action_lower_bound = bounds.action_lower_bound
        result_metrics.single_arm_actions = bounds.single_arm_actions
        result_metrics.single_arm_actions_exact = bounds.mfvs_exact
        result_metrics.steps = len(steps)
        result_metrics.step_lower_bound = bounds.step_lower_bound
        result_metrics.makespan_s = float(metrics["makespan_s"])
        result_metrics.plan_time_s = float(metrics["plan_time_s"])
        result_metrics.ik_time_s = float(ik)
        result_metrics.motion_time_s = float(motion)
        result_metrics.synchronous_steps = metrics["modes"]["synchronous"]
        result_metrics.untangled_steps = metrics["modes"]["untangled"]
        result_metrics.sequential_steps = metrics["modes"]["sequential"]
        return self._result(
            goal_handle,
            status,
            message,
            metrics=result_metrics,
            plan_file=str(path),
            final_arrangement=arrangement_to_msg(objects, current),
        )
