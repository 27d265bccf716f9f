"""The ``/sdar/rearrange`` action: SDAR-T in-process → ``/sdar/plan_motion`` → execution.

Each step: SDAR-T proposes candidates, the motion planner picks and plans one.
PLAN_ONLY advances the world model to the arrangement the planner reports and
starts the next step from the last trajectory point. EXECUTE sends the motion
to ``/sdar/execute_motion`` (the UR driver shim), observes ``/sdar/objects``
and ``/joint_states`` again and plans the next step from what is on the table:
drift within the execution tolerance counts as where the plan put it, anything
beyond is re-planned from its observed pose. Feedback per step and phase,
cancel (between steps, or during execution through the shim), and the whole
plan, as executed, written as ``sdar-plan/1``.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path

from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sdar_description.tabletop import TabletopLimits, cell_summary, joint_names
from sensor_msgs.msg import JointState

from sdar_interfaces.action import ExecuteDualArmMotion, Rearrange
from sdar_interfaces.msg import ArmState, Arrangement
from sdar_interfaces.srv import PlanMotion, ScheduleAsync

from .accounting import ADDED_SINGLE_ARM, candidate_key
from .arm_activity import arm_idle_fractions
from .arrangement import Shape
from .atomic_io import check_writable
from .conversions import (
    arrangement_from_msg,
    arrangement_to_msg,
    problem_from_msgs,
    sub_task_to_msg,
    task_plan_to_msg,
)
from .feasibility import InfeasibleError, check_arrangement, check_objects
from .observation import reconcile
from .plan_format import plan_document, write_plan
from .rearrange_async import run_blocks
from .rearrange_records import step_from_motion
from .sdar_t import TaskPlannerOptions
from .session import (
    SUCCESS,
    PlanOnlyWorld,
    RearrangeSession,
    StepOutcome,
    Stop,
    World,
)
from .steady_alarms import SteadyAlarms

_STATUS_NAMES = {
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
_STATUS_CODES = {name: code for code, name in _STATUS_NAMES.items()}
# /sdar/objects from a perception node is often best effort: a best-effort subscription
# matches both reliable and best-effort publishers (a reliable one matches only reliable).
OBJECTS_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)


@dataclass(frozen=True)  # no slots: the node reads the defaults off the class
class ExecutionParams:
    """How EXECUTE mode judges the table and the shim.

    Attributes:
        position_tolerance: observed drift [m] within which an object counts as where
            the plan put it (open-loop placement leaves a few mm).
        angle_tolerance: the same for yaw [rad].
        silence_timeout: longest time [s] without feedback from /sdar/execute_motion.
        observe_settle: how long after the arms stop [s, /joint_states clock] an
            observation must be stamped to be used.
    """

    position_tolerance: float = 0.01
    angle_tolerance: float = 0.05
    silence_timeout: float = 15.0
    observe_settle: float = 0.3


class RearrangeAction:
    """Action server for Rearrange, owned by the task planner node."""

    def __init__(
        self, node: Node, *, limits: TabletopLimits, options: TaskPlannerOptions, cell: dict
    ) -> None:
        self.node = node
        self.limits, self.options, self.cell = limits, options, cell
        self.configure(
            output_dir=Path("sdar_plans"),
            service_timeout=30.0,
            observe_timeout=10.0,
            max_steps=200,
            execution=ExecutionParams(),
        )
        self.joint_names = joint_names(cell)
        home = list(cell["arms"]["home"])
        self.home = home + home
        # Every wait that guards against silence runs on the steady clock: with
        # use_sim_time a stopped /clock would stop a node-clock timer, and its watchdog.
        self._alarms = SteadyAlarms(node)
        self._goal_lock = threading.Lock()
        self._active_goal: str | None = None
        group = ReentrantCallbackGroup()
        self.client = node.create_client(PlanMotion, "/sdar/plan_motion", callback_group=group)
        self.schedule_client = node.create_client(
            ScheduleAsync, "/sdar/schedule_async", callback_group=group
        )
        self.latest_objects: Arrangement | None = None
        node.create_subscription(
            Arrangement, "/sdar/objects", self._on_objects, OBJECTS_QOS, callback_group=group
        )
        self.executor_client = ActionClient(
            node, ExecuteDualArmMotion, "/sdar/execute_motion", callback_group=group
        )
        self.joint_positions: dict[str, float] = {}
        self.joint_stamp = 0.0  # [s] stamp of the latest /joint_states
        node.create_subscription(
            JointState,
            "/joint_states",
            self._on_joints,
            10,
            callback_group=MutuallyExclusiveCallbackGroup(),  # in order, one at a time
        )
        # The goal of the running Rearrange, latched (markers and recordings show it).
        self.goal_publisher = node.create_publisher(
            Arrangement,
            "/sdar/goal_arrangement",
            QoSProfile(
                depth=1,
                durability=DurabilityPolicy.TRANSIENT_LOCAL,
                reliability=ReliabilityPolicy.RELIABLE,
            ),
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

    def configure(
        self,
        *,
        output_dir: Path,
        service_timeout: float,
        observe_timeout: float,
        max_steps: int,
        execution: ExecutionParams,
    ) -> None:
        """Set (or change at run time) how goals run; read as each goal goes."""
        self.output_dir, self.max_steps = output_dir, max_steps
        self.service_timeout, self.observe_timeout = service_timeout, observe_timeout
        self.exec_pos_tol = execution.position_tolerance
        self.exec_angle_tol = execution.angle_tolerance
        self.execution_silence = execution.silence_timeout
        self.observe_settle = execution.observe_settle

    def _on_objects(self, msg: Arrangement) -> None:
        self.latest_objects = msg

    def _on_joints(self, msg: JointState) -> None:
        self.joint_positions.update(zip(msg.name, (float(v) for v in msg.position), strict=False))
        self.joint_stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec

    async def _sleep(self, seconds: float) -> None:
        """Sleep on the steady clock (a stalled /clock must not stall a watchdog)."""
        await self._alarms.sleep(seconds)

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

        self._alarms.at(time.monotonic() + self.service_timeout, expire)
        return await future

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

    async def _observe(self, after_stamp: float | None) -> Arrangement | None:
        """The next arrangement on /sdar/objects stamped after ``after_stamp`` [s]."""
        deadline = time.monotonic() + self.observe_timeout
        while True:
            msg = self.latest_objects
            if msg is not None:
                stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
                if after_stamp is None or stamp >= after_stamp or stamp == 0.0:
                    return msg
            if time.monotonic() > deadline:
                return None
            await self._sleep(0.05)

    async def _measured_q(self) -> list[float] | None:
        """The 12 arm joint positions from /joint_states (None when not all are seen)."""
        deadline = time.monotonic() + self.observe_timeout
        while not all(j in self.joint_positions for j in self.joint_names):
            if time.monotonic() > deadline:
                return None
            await self._sleep(0.05)
        return [self.joint_positions[j] for j in self.joint_names]

    async def _run_motion(self, goal_handle, motion, index: int) -> tuple[int, str]:
        """Execute one step's motion through /sdar/execute_motion.

        Returns (Rearrange status, message). A shim that stops answering (no feedback
        for ``execution_silence`` seconds) fails the goal instead of hanging it.
        """
        if not self.executor_client.wait_for_server(timeout_sec=0.0):
            deadline = time.monotonic() + self.service_timeout
            while not self.executor_client.server_is_ready():
                if time.monotonic() > deadline:
                    return (
                        Rearrange.Result.SERVICE_UNAVAILABLE,
                        f"step {index}: no /sdar/execute_motion action server within "
                        f"{self.service_timeout:.0f} s (is ur_driver_shim_node running?)",
                    )
                await self._sleep(0.1)
        heard = [time.monotonic()]

        def on_feedback(_msg) -> None:
            heard[0] = time.monotonic()

        sent = self.executor_client.send_goal_async(
            ExecuteDualArmMotion.Goal(motion=motion), feedback_callback=on_feedback
        )
        while not sent.done():
            if time.monotonic() - heard[0] > self.execution_silence:
                return (
                    Rearrange.Result.SERVICE_UNAVAILABLE,
                    f"step {index}: /sdar/execute_motion did not accept the motion",
                )
            await self._sleep(0.02)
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
            if time.monotonic() - heard[0] > self.execution_silence:
                return (
                    Rearrange.Result.EXECUTION_FAILED,
                    f"step {index}: /sdar/execute_motion went silent for "
                    f"{self.execution_silence:.0f} s (did ur_driver_shim_node stop?)",
                )
            await self._sleep(0.02)
        outcome = result.result().result
        if outcome.error_code == ExecuteDualArmMotion.Result.SUCCESSFUL:
            return Rearrange.Result.SUCCEEDED, ""
        if canceling or outcome.error_code == ExecuteDualArmMotion.Result.CANCELED:
            return Rearrange.Result.CANCELED, f"canceled during the execution of step {index}"
        return (
            Rearrange.Result.EXECUTION_FAILED,
            f"step {index}: execution failed ({outcome.error_code}): {outcome.error_string}",
        )

    async def _execute(self, goal_handle) -> Rearrange.Result:
        """Run a goal; one at a time.

        A goal arriving while another runs ends at once with BUSY, naming the active
        goal, which goes on untouched: two goals never plan or drive the arms together.
        """
        goal_id = bytes(goal_handle.goal_id.uuid).hex()
        with self._goal_lock:
            active = self._active_goal
            if active is None:
                self._active_goal = goal_id
        if active is not None:
            return self._result(
                goal_handle,
                Rearrange.Result.BUSY,
                f"goal {goal_id[:8]} refused: goal {active[:8]} is running (one goal at a "
                "time; cancel it or wait for its result)",
            )
        try:
            return await self._rearrange(goal_handle)
        except Exception as err:  # never leave a goal with a default (SUCCEEDED) result
            self.node.get_logger().error(f"rearrange crashed: {err!r}")
            return self._result(
                goal_handle, Rearrange.Result.PLANNING_FAILED, f"internal error: {err!r}"
            )
        finally:
            with self._goal_lock:
                self._active_goal = None

    async def _rearrange(self, goal_handle) -> Rearrange.Result:
        goal = goal_handle.request
        executing = goal.mode == Rearrange.Goal.EXECUTE
        if goal.mode not in (Rearrange.Goal.PLAN_ONLY, Rearrange.Goal.EXECUTE):
            return self._result(
                goal_handle,
                Rearrange.Result.INVALID_GOAL,
                f"unknown mode {goal.mode} (PLAN_ONLY=0, EXECUTE=1)",
            )
        if executing and goal.start.objects:
            return self._result(
                goal_handle,
                Rearrange.Result.INVALID_GOAL,
                "EXECUTE observes the start on /sdar/objects: leave start empty",
            )
        path = (
            Path(goal.plan_file)
            if goal.plan_file
            else self.output_dir / f"rearrange-{int(time.time())}.json"
        )
        if (reason := check_writable(path)) is not None:
            return self._result(
                goal_handle,
                Rearrange.Result.INVALID_GOAL,
                f"plan_file {str(path)!r}: {reason}",
            )
        start = goal.start
        if not start.objects:
            start = await self._observe(None)
            if start is None:
                return self._result(
                    goal_handle,
                    Rearrange.Result.OBSERVATION_FAILED,
                    f"no arrangement on /sdar/objects within "
                    f"{self.observe_timeout:.0f} s and no start given",
                )
        try:
            objects, current, target = problem_from_msgs(start, goal.goal)
            check_objects(objects.values(), self.limits)
            check_arrangement(objects, target, self.limits, name="goal")
            if executing:  # drift within the tolerance at the goal counts as there
                current = reconcile(
                    current,
                    current,
                    target,
                    position_tol=self.exec_pos_tol,
                    angle_tol=self.exec_angle_tol,
                ).poses
            check_arrangement(objects, current, self.limits, name="start")
        except (ValueError, InfeasibleError) as err:
            return self._result(goal_handle, Rearrange.Result.INVALID_GOAL, str(err))
        self.goal_publisher.publish(goal.goal)
        options = self.options
        motion = _PlanMotionService(self, goal_handle, objects, goal.allow_fallbacks)
        world: World
        asynchronous = bool(goal.asynchronous)
        q_start = list(self.home)
        if executing and not asynchronous:
            world = _ExecutedWorld(self, goal_handle, objects, target, motion)
        else:  # asynchronous: every step planned first, then scheduled (and run) in blocks
            world = PlanOnlyWorld(cancel=lambda: goal_handle.is_cancel_requested)
            if executing:
                measured = await self._measured_q()
                if measured is None:
                    return self._result(
                        goal_handle,
                        Rearrange.Result.OBSERVATION_FAILED,
                        f"no /joint_states for {self.joint_names}",
                    )
                q_start = measured
        session = RearrangeSession(
            objects,
            current,
            target,
            options,
            motion,
            q_start=q_start,
            world=world,
            max_steps=goal.max_steps or self.max_steps,
        )
        run = await session.run()
        status = _STATUS_CODES.get(run.status, Rearrange.Result.PLANNING_FAILED)
        message, metrics, steps, bounds = run.message, run.metrics, run.steps, run.bounds
        final_seen = getattr(world, "last_observed", None) or run.final
        timelines = None
        if asynchronous and run.success:
            status, message, metrics, steps, final_seen, timelines = await self._asynchronous(
                goal_handle, objects, current, target, run, executing, motion, goal.max_steps
            )
        success = status == Rearrange.Result.SUCCEEDED
        try:
            document = plan_document(
                instance_name=path.stem,
                success=success,
                status=_STATUS_NAMES[status],
                message=message,
                cell=cell_summary(self.cell),
                joint_names=self.joint_names,
                metrics=metrics,
                steps=steps,
            )
            if timelines is not None:
                document["timelines"] = timelines
            write_plan(document, path)
        except OSError as err:
            outcome = f"{_STATUS_NAMES[status]}{': ' + message if message else ''}"
            status = Rearrange.Result.FILE_ERROR
            message = (
                f"the plan ({outcome}) could not be written to {str(path)!r}: {err.strerror or err}"
            )
        result_metrics = Rearrange.Result().metrics
        result_metrics.actions = metrics["actions"]
        result_metrics.action_lower_bound = bounds.action_lower_bound
        result_metrics.single_arm_actions = bounds.single_arm_actions
        result_metrics.single_arm_actions_exact = bounds.mfvs_exact
        # Dual-arm steps planned (an asynchronous plan runs them in fewer blocks).
        result_metrics.steps = int(metrics.get("steps", len(steps)))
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
        return self._result(
            goal_handle,
            status,
            message,
            metrics=result_metrics,
            plan_file=str(path),
            final_arrangement=arrangement_to_msg(objects, final_seen),
        )

    async def _asynchronous(
        self, goal_handle, objects, current, target, run, executing, motion, max_steps
    ):
        """SDAR async on a planned session (:mod:`.rearrange_async`).

        Returns (status, message, metrics, steps, final arrangement, timelines header).
        """

        def feedback(index: int, phase: int, message: str) -> None:
            goal_handle.publish_feedback(
                Rearrange.Feedback(step_index=index, phase=phase, message=message)
            )

        out = await run_blocks(
            self, goal_handle, objects, current, target, run.steps, execute=executing,
            feedback=feedback,
        )  # fmt: skip
        steps = list(out.steps)
        metrics = {
            **run.metrics,
            "makespan_s": round(out.makespan_s, 4),
            "synchronous_makespan_s": round(out.synchronous_makespan_s, 4),
            "arm_idle_fraction": arm_idle_fractions([s.to_dict() for s in steps]),
            "execution_time_s": round(out.execution_time_s, 3),
        }
        status, message, final = out.status, out.message, out.current
        if out.deviated and status == Rearrange.Result.SUCCEEDED:
            # The rest step by step from the observed table, as without ``asynchronous``.
            self.node.get_logger().warning(f"{out.deviated}: the rest step by step")
            measured = await self._measured_q()
            world = _ExecutedWorld(self, goal_handle, objects, target, motion)
            rest = await RearrangeSession(
                objects,
                out.current,
                target,
                self.options,
                motion,
                q_start=measured or list(self.home),
                world=world,
                max_steps=max_steps or self.max_steps,
            ).run()
            for step in rest.steps:
                step.index = len(steps)
                steps.append(step)
            status = _STATUS_CODES.get(rest.status, Rearrange.Result.PLANNING_FAILED)
            message = f"{out.deviated}: the rest step by step; {rest.message}".rstrip("; ")
            final = world.last_observed or rest.final
            metrics["makespan_s"] = round(metrics["makespan_s"] + rest.metrics["makespan_s"], 4)
            metrics["execution_time_s"] += rest.metrics["execution_time_s"]
            metrics["replanned"] = [out.deviated, *rest.metrics.get("replanned", [])]
            done = out.steps  # the blocks run before the deviation, then the rest's steps
            metrics["actions"] = sum(len(b.moves) for b in done) + rest.metrics["actions"]
            metrics["steps"] = (
                sum(len(b.extra.get("steps", [0])) for b in done) + rest.metrics["steps"]
            )
        return status, message, metrics, steps, final, out.timelines


class _PlanMotionService:
    """The session's motion layer: ``/sdar/plan_motion`` in the motion planner node."""

    def __init__(self, action: RearrangeAction, goal_handle, objects, allow_fallbacks: bool):
        self.action, self.goal_handle = action, goal_handle
        self.objects, self.allow_fallbacks = objects, allow_fallbacks
        self.index = self.remaining = 0  # of the step being planned (feedback)

    async def plan(self, task_plan, current, goal, q, *, accept, index=0) -> StepOutcome:
        """One step planned by SDAR-M over DDS (feedback: MOTION_PLANNING)."""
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
        request = PlanMotion.Request(
            task_plan=task_plan_to_msg(task_plan),
            current=arrangement_to_msg(self.objects, current),
            goal=arrangement_to_msg(self.objects, goal),
            left_state=ArmState(arm="left", object_id=-1),
            right_state=ArmState(arm="right", object_id=-1),
            joint_state=JointState(name=self.action.joint_names, position=list(q)),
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
        )


class _ExecutedWorld:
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
        """The measured arm joints (the arms end a step near, not at, the plan)."""
        measured = await self.action._measured_q()
        if measured is None:
            return Stop("OBSERVATION_FAILED", f"no /joint_states for {self.action.joint_names}")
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
        status, message = await self.action._run_motion(
            self.goal_handle, outcome.payload.motion, index
        )
        elapsed = time.perf_counter() - t_exec
        self.execution_time_s += elapsed
        outcome.step.extra["execution"] = {"wall_time_s": round(elapsed, 3)}
        if status != Rearrange.Result.SUCCEEDED:
            return Stop(_STATUS_NAMES[status], message)
        return None

    async def observe(self, outcome: StepOutcome, planned, index: int):
        """The table after the step: drift within tolerance counts as where the plan put it."""
        assert outcome.step is not None
        self._feedback(outcome, index, Rearrange.Feedback.OBSERVING, "observing the table")
        action = self.action
        seen = await action._observe(action.joint_stamp + action.observe_settle)
        if seen is None:
            return Stop(
                "OBSERVATION_FAILED", f"after step {index}: no arrangement on /sdar/objects"
            )
        try:
            _, observed = arrangement_from_msg(seen, name="observed")
            found = reconcile(
                planned,
                observed,
                self.target,
                position_tol=action.exec_pos_tol,
                angle_tol=action.exec_angle_tol,
                symmetric=[i for i, o in self.objects.items() if o.shape is Shape.CYLINDER],
            )
            check_arrangement(self.objects, found.poses, action.limits, name="observed")
        except (ValueError, InfeasibleError) as err:
            return Stop("OBSERVATION_FAILED", f"after step {index}: {err}")
        self.last_observed = observed
        outcome.step.extra["execution"]["observed_error_mm"] = {
            str(i): round(e[0] * 1000, 1) for i, e in sorted(found.errors.items())
        }
        if found.moved:
            note = f"after step {index}: " + "; ".join(found.moved.values())
            self.replanned.append(note)
            outcome.step.extra["execution"]["replanned"] = list(found.moved.values())
            action.node.get_logger().warning(f"{note}: re-planning from the table")
        return found.poses
