"""The ``/sdar/rearrange`` action: SDAR-T in-process → ``/sdar/plan_motion`` → execution.

Each step: SDAR-T proposes candidates, the motion planner picks and plans one.
PLAN_ONLY advances the world model to the arrangement the planner reports and
starts the next step from the last trajectory point. EXECUTE sends the motion
to ``/sdar/execute_motion`` (the UR driver shim), observes ``/sdar/objects``
and ``/joint_states`` again and plans the next step from what is on the table:
drift within the execution tolerance counts as where the plan put it, anything
beyond is re-planned from its observed pose. Feedback per step and phase,
cancel (between steps, or during execution through the shim), and the whole
plan, as executed, written as ``sdar-plan/1``. The motion layer and EXECUTE's world
are in :mod:`.rearrange_worlds`, the ``asynchronous`` goal in :mod:`.rearrange_async`.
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
from sdar_description.tabletop import (
    TabletopLimits,
    cell_summary,
    gripper_joint_names,
    joint_names,
)
from sensor_msgs.msg import JointState

from sdar_interfaces.action import ExecuteDualArmMotion, Rearrange
from sdar_interfaces.msg import Arrangement
from sdar_interfaces.srv import PlanMotion, ScheduleAsync

from .atomic_io import check_writable
from .conversions import (
    arrangement_to_msg,
    problem_from_msgs,
)
from .feasibility import InfeasibleError, check_arrangement, check_objects
from .observation import reconcile
from .plan_format import plan_document, write_plan
from .rearrange_async import rearrange_asynchronous
from .rearrange_worlds import (
    STATUS_CODES,
    STATUS_NAMES,
    ExecutedWorld,
    PlanMotionService,
    rearrange_metrics,
)
from .sdar_t import TaskPlannerOptions
from .session import (
    PlanOnlyWorld,
    RearrangeSession,
    World,
)
from .steady_alarms import SteadyAlarms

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
        joint_tolerance: measured arm joints within this [rad] (each) of where the plan
            left them count as there: the next step is planned from the plan's
            configuration, so that EXECUTE plans what PLAN_ONLY plans (MoveIt's
            ``allowed_start_tolerance`` plays this part, 0.01 rad by default).
        silence_timeout: longest time [s] without feedback from /sdar/execute_motion.
        observe_settle: how long after the arms stop [s, /joint_states clock] an
            observation must be stamped to be used.
    """

    position_tolerance: float = 0.01
    angle_tolerance: float = 0.05
    joint_tolerance: float = 0.001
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
        self.finger_names = gripper_joint_names(cell)
        self.max_opening = float(cell["gripper"]["max_opening"])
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
        self.exec_joint_tol = execution.joint_tolerance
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

    async def _measured_q(self, planned: list[float] | None = None) -> list[float] | None:
        """The 12 arm joint positions from /joint_states (None when not all are seen).

        With ``planned``: that configuration when every measured joint is within
        ``execution_joint_tolerance`` of it (the arms stop near, not at, a plan's end;
        planning from the plan keeps EXECUTE's answers those of PLAN_ONLY).
        """
        deadline = time.monotonic() + self.observe_timeout
        while not all(j in self.joint_positions for j in self.joint_names):
            if time.monotonic() > deadline:
                return None
            await self._sleep(0.05)
        measured = [self.joint_positions[j] for j in self.joint_names]
        if planned is not None and all(
            abs(m - p) <= self.exec_joint_tol for m, p in zip(measured, planned, strict=True)
        ):
            return list(planned)
        return measured

    def _measured_fingers(self) -> list[float] | None:
        """Both finger joints from /joint_states as last heard (None when a gripper is silent)."""
        seen = [self.joint_positions.get(j) for j in self.finger_names]
        return None if None in seen else [float(v) for v in seen]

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
        motion = PlanMotionService(self, goal_handle, objects, goal.allow_fallbacks)
        world: World
        asynchronous = bool(goal.asynchronous)
        q_start = list(self.home)
        if executing and not asynchronous:
            world = ExecutedWorld(self, goal_handle, objects, target, motion)
        else:  # asynchronous: every step planned first, then scheduled (and run) in blocks
            world = PlanOnlyWorld(cancel=lambda: goal_handle.is_cancel_requested)
            if executing:
                measured = await self._measured_q(q_start)
                if measured is None:
                    return self._result(
                        goal_handle,
                        Rearrange.Result.OBSERVATION_FAILED,
                        f"no /joint_states for {self.joint_names}",
                    )
                q_start = measured
                motion.observed_fingers(self._measured_fingers())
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
        status = STATUS_CODES.get(run.status, Rearrange.Result.PLANNING_FAILED)
        message, metrics, steps, bounds = run.message, run.metrics, run.steps, run.bounds
        final_seen = getattr(world, "last_observed", None) or run.final
        timelines = None
        if asynchronous and run.success:
            status, message, metrics, steps, final_seen, timelines = await rearrange_asynchronous(
                self, goal_handle, objects, current, target, run, executing, motion, goal.max_steps
            )
        success = status == Rearrange.Result.SUCCEEDED
        try:
            document = plan_document(
                instance_name=path.stem,
                success=success,
                status=STATUS_NAMES[status],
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
            outcome = f"{STATUS_NAMES[status]}{': ' + message if message else ''}"
            status = Rearrange.Result.FILE_ERROR
            message = (
                f"the plan ({outcome}) could not be written to {str(path)!r}: {err.strerror or err}"
            )
        result_metrics = rearrange_metrics(metrics, bounds, steps=len(steps))
        return self._result(
            goal_handle,
            status,
            message,
            metrics=result_metrics,
            plan_file=str(path),
            final_arrangement=arrangement_to_msg(objects, final_seen),
        )
