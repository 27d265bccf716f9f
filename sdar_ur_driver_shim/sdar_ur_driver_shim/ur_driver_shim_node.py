"""ROS 2 node: executes a DualArmMotion on two ur_robot_driver instances (or the sim bridge).

Action ``/sdar/execute_motion`` (ExecuteDualArmMotion): splits the 12-DoF
trajectory into one JointTrajectory per arm on each driver's JTC topic, both
stamped with one start time. The motion runs in segments between gripper events
(the planner puts them where both arms rest): each segment is followed to its
goal, then the grippers are commanded and confirmed from their finger joints on
/joint_states before the arms move on. Path and goal tolerances are watched in
scaled time (a slowed driver is followed); a start far from the first point is
refused; on cancel, both arms stop with a short deceleration.
"""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import numpy as np
from builtin_interfaces.msg import Duration, Time
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sdar_description.cell import load_cell
from sdar_description.config_paths import default_cell_file
from sdar_task_planner.node_parameters import ConfigurationError, ParameterError
from sdar_task_planner.steady_alarms import SteadyAlarms
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from sdar_interfaces.action import ExecuteDualArmMotion
from sdar_interfaces.msg import DualArmMotion, GripperEvent
from sdar_task_planner import node_parameters

from .async_runner import AsyncRun, plan_stages
from .execution import (
    ClockRate,
    FingerWatch,
    InvalidJointsError,
    JointLimits,
    ScaledClock,
    check_trajectory,
    deceleration,
    finger_travel,
    segments,
    split,
)
from .parameters import ARMS, SPECS, ShimParams, check_combination

Result = ExecuteDualArmMotion.Result
SUFFIXES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
# io_and_status_controller publishes robot_program_running latched: the driver's
# ur_controllers/src/gpio_controller.cpp creates "~/robot_program_running" with
# SystemDefaultsQoS().transient_local() and publishes on change only
# (UniversalRobots/Universal_Robots_ROS2_Driver @ b17a72ce). A late subscriber needs
# transient-local durability to get the current state at all.
PROGRAM_RUNNING_QOS = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def _seconds(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


class UrDriverShimNode(Node):
    """Action server in front of two UR drivers; one goal at a time."""

    def __init__(self) -> None:
        super().__init__("ur_driver_shim")
        self.params = ShimParams.from_values(node_parameters.declare(self, SPECS))
        if (reason := check_combination(self.params)) is not None:
            raise ParameterError("gripper_joint_range/prefixes", "", reason)
        cell_file = self.params.cell_file or str(default_cell_file())
        try:
            cell = load_cell(cell_file)
        except (ValueError, OSError) as err:
            message = " ".join(str(err).split())
            raise ConfigurationError(f"parameter 'cell_file' = {cell_file!r}: {message}") from None
        self.limits = JointLimits(
            position_min=np.tile(cell.limits.position_min, 2),
            position_max=np.tile(cell.limits.position_max, 2),
            velocity=np.tile(cell.limits.velocity, 2),
            acceleration=np.tile(cell.limits.acceleration, 2),
            tolerance=self.params.limit_tolerance,
        )
        node_parameters.watch(self, SPECS, self._apply_parameters)
        self.arms = {arm: self.params.prefix(arm) for arm in ARMS}
        self.joints = {arm: [f"{p}{s}" for s in SUFFIXES] for arm, p in self.arms.items()}
        self.all_joints = self.joints["left"] + self.joints["right"]
        self.finger_joint = {arm: f"{p}gripper_finger_joint" for arm, p in self.arms.items()}
        group = ReentrantCallbackGroup()
        self.state: dict[str, tuple[float, float]] = {}
        self.have_state = False
        self.state_stamp = 0.0  # [s] header stamp of the latest /joint_states
        self.clock_rate = ClockRate()  # driver seconds per wall second (1 on a robot)
        self.state_wall = time.monotonic()  # [s, steady] when the latest /joint_states came
        self.scaling = dict.fromkeys(self.arms, 1.0)  # factor in [0, 1]
        self.program_running: dict[str, bool | None] = dict.fromkeys(self.arms)  # None = unheard
        self._goal_lock = threading.Lock()
        self._active_goal: str | None = None  # id of the goal driving the arms
        self._alarms = SteadyAlarms(self)
        self._warned: dict[str, float] = {}
        # One at a time and in order: concurrent callbacks would mix positions and
        # stamps of different measurements.
        self.create_subscription(
            JointState,
            self.params.joint_states_topic,
            self._on_joints,
            10,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.jtc, self.grippers = {}, {}
        for arm in self.arms:
            self.jtc[arm] = self.create_publisher(
                JointTrajectory, self.params.topic(arm, "trajectory_topic"), 10
            )
            self.grippers[arm] = self.create_publisher(
                Float64MultiArray, self.params.topic(arm, "gripper_topic"), 10
            )
            self.create_subscription(
                Float64,
                self.params.topic(arm, "speed_scaling_topic"),
                lambda m, a=arm: self._on_scaling(a, m),
                10,
                callback_group=group,
            )
            self.create_subscription(
                Bool,
                self.params.topic(arm, "program_running_topic"),
                lambda m, a=arm: self._on_program_running(a, m),
                PROGRAM_RUNNING_QOS,
                callback_group=group,
            )
        self.server = ActionServer(
            self,
            ExecuteDualArmMotion,
            "/sdar/execute_motion",
            self._execute,
            goal_callback=lambda _: GoalResponse.ACCEPT,
            cancel_callback=lambda _: CancelResponse.ACCEPT,
            callback_group=group,
        )
        self.get_logger().info(
            "driver shim ready on /sdar/execute_motion: "
            + "; ".join(f"{arm}: {self.params.topic(arm, 'trajectory_topic')}" for arm in self.arms)
        )

    def _apply_parameters(self, changes) -> str | None:
        params = replace(
            self.params,
            **{k: tuple(v) if k == "gripper_joint_range" else v for k, v in changes.items()},
        )
        if (reason := check_combination(params)) is not None:
            return reason
        self.params = params
        self.limits = replace(self.limits, tolerance=params.limit_tolerance)
        return None

    def _warn_throttled(self, key: str, message: str, period: float = 5.0) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -1e9) >= period:
            self._warned[key] = now
            self.get_logger().warning(message)

    def _on_scaling(self, arm: str, msg: Float64) -> None:
        # ur_robot_driver publishes percent: ur_controllers/src/
        # speed_scaling_state_broadcaster.cpp publishes
        # `state_interfaces_[0].get_value() * 100.0` (UniversalRobots/
        # Universal_Robots_ROS2_Driver @ 00442cc8), although its README says 0..1.
        percent = float(msg.data)
        if not np.isfinite(percent) or percent < 0.0:
            self._warn_throttled(
                f"scaling-{arm}",
                f"{arm} speed scaling {percent} on {self.params.topic(arm, 'speed_scaling_topic')}"
                " ignored: expected percent in [0, 100]",
            )
            return
        self.scaling[arm] = min(percent / 100.0, 1.0)

    def _on_program_running(self, arm: str, msg: Bool) -> None:
        running = bool(msg.data)
        if self.program_running[arm] is not None and running != self.program_running[arm]:
            self.get_logger().warning(f"{arm} robot program {'started' if running else 'stopped'}")
        self.program_running[arm] = running

    def _on_joints(self, msg: JointState) -> None:
        if len(msg.position) != len(msg.name) or not all(np.isfinite(msg.position)):
            self._warn_throttled(
                "joints",
                f"{self.params.joint_states_topic} ignored: {len(msg.name)} names, "
                f"{len(msg.position)} positions, finite: {bool(np.all(np.isfinite(msg.position)))}",
            )
            return
        stamp = _seconds(msg.header.stamp)
        if stamp < self.state_stamp - 1.0:
            self.get_logger().warning(
                f"/joint_states went back {self.state_stamp - stamp:.1f} s (driver or "
                "simulation restarted): following the new time base"
            )
        elif stamp < self.state_stamp:
            return  # an older measurement delivered late
        velocities = (
            list(msg.velocity)
            if len(msg.velocity) == len(msg.name) and all(np.isfinite(msg.velocity))
            else [0.0] * len(msg.name)
        )
        for name, q, v in zip(msg.name, msg.position, velocities, strict=True):
            self.state[name] = (float(q), float(v))
        self.have_state = all(j in self.state for j in self.all_joints)
        self.state_stamp = stamp
        self.state_wall = time.monotonic()
        self.clock_rate.add(self.state_wall, stamp)

    def _q(self) -> np.ndarray:
        return np.array([self.state[j][0] for j in self.all_joints])

    def _qd(self) -> np.ndarray:
        return np.array([self.state[j][1] for j in self.all_joints])

    async def _sleep_wall(self, seconds: float) -> None:
        """Sleep on the steady clock (the sim clock may stall or not run yet)."""
        await self._alarms.sleep(seconds)

    def _send(self, arm: str, joints, q, qd, times, start: float) -> None:
        ns = round(start * 1e9)
        msg = JointTrajectory(joint_names=list(joints))
        msg.header.stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        for k, t in enumerate(times):
            tn = round(float(t) * 1e9)
            msg.points.append(
                JointTrajectoryPoint(
                    positions=q[k].tolist(),
                    velocities=[] if qd is None else qd[k].tolist(),
                    time_from_start=Duration(sec=tn // 1_000_000_000, nanosec=tn % 1_000_000_000),
                )
            )
        self.jtc[arm].publish(msg)

    def _stop(self) -> None:
        """Send both arms a short deceleration from their current state."""
        q, qd = self._q(), self._qd()
        stop_q, stop_qd = deceleration(q, qd, duration=self.params.stop_time)
        for k, arm in enumerate(self.arms):
            sl = slice(6 * k, 6 * k + 6)
            self._send(
                arm,
                self.joints[arm],
                stop_q[:, sl][1:],
                stop_qd[:, sl][1:],
                [self.params.stop_time],
                0.0,
            )

    def _finish(self, goal_handle, code: int, message: str, *, canceled: bool = False):
        if canceled:
            goal_handle.canceled()
        elif code == Result.SUCCESSFUL:
            goal_handle.succeed()
        else:
            goal_handle.abort()
            self.get_logger().warning(f"execution failed ({code}): {message}")
        return Result(error_code=code, error_string=message)

    async def _execute(self, goal_handle):
        """Run a goal; one at a time.

        A goal arriving while another drives the arms ends at once with BUSY, naming
        the active goal, which goes on untouched.
        """
        goal_id = bytes(goal_handle.goal_id.uuid).hex()
        with self._goal_lock:
            active = self._active_goal
            if active is None:
                self._active_goal = goal_id
        if active is not None:
            return self._finish(
                goal_handle,
                Result.BUSY,
                f"goal {goal_id[:8]} refused: goal {active[:8]} is executing (one goal at a "
                "time; cancel it or wait for its result)",
            )
        try:
            return await self._run(goal_handle)
        except Exception as err:  # never a default (SUCCESSFUL) result for a crashed goal
            self.get_logger().error(f"execution crashed: {err!r}")
            if self.have_state:
                self._stop()
            return self._finish(goal_handle, Result.INTERNAL_ERROR, f"internal error: {err!r}")
        finally:
            with self._goal_lock:
                self._active_goal = None

    def _check_goal(self, goal):
        """The validated trajectory and segments of a goal; raises ValueError/InvalidJointsError."""
        p = self.params
        for name in ("path_tolerance", "goal_tolerance", "goal_time_tolerance"):
            value = getattr(goal, name)
            if not np.isfinite(value) or value < 0.0:
                raise ValueError(f"goal {name} {value} must be finite and >= 0 (0 = default)")
        jt = goal.motion.trajectory
        traj = check_trajectory(
            jt.joint_names,
            [_seconds(pt.time_from_start) for pt in jt.points],
            [list(pt.positions) for pt in jt.points],
            [list(pt.velocities) for pt in jt.points],
            self.all_joints,
            qdd=[list(pt.accelerations) for pt in jt.points],
            limits=self.limits,
        )
        events = list(goal.motion.gripper_events)
        for k, e in enumerate(events):
            if e.arm not in self.arms or e.action not in (GripperEvent.OPEN, GripperEvent.CLOSE):
                raise ValueError(
                    f"gripper event {k}: arm {e.arm!r} action {e.action!r}: arms are "
                    f"{list(self.arms)}, actions {GripperEvent.OPEN!r}/{GripperEvent.CLOSE!r}"
                )
            if not (np.isfinite(e.opening) and 0.0 <= e.opening <= p.gripper_max_opening):
                raise ValueError(
                    f"gripper event {k} ({e.arm}): opening {e.opening} m is outside "
                    f"0..{p.gripper_max_opening} m"
                )
        if goal.motion.mode == DualArmMotion.ASYNCHRONOUS:
            return traj, events, plan_stages(traj, events, self.joints)
        plan = segments(traj, [_seconds(e.time_from_start) for e in events])
        return traj, events, plan

    async def _run(self, goal_handle):
        goal = goal_handle.request
        p = self.params
        path_tol = goal.path_tolerance or p.path_tolerance
        goal_tol = goal.goal_tolerance or p.goal_tolerance
        goal_time_tol = goal.goal_time_tolerance or p.goal_time_tolerance
        try:
            traj, events, plan = self._check_goal(goal)
        except InvalidJointsError as err:
            return self._finish(goal_handle, Result.INVALID_JOINTS, str(err))
        except ValueError as err:
            return self._finish(goal_handle, Result.INVALID_GOAL, str(err))
        deadline = time.monotonic() + p.joint_state_timeout
        while not self.have_state and time.monotonic() < deadline:
            await self._sleep_wall(0.05)
        if not self.have_state:
            return self._finish(
                goal_handle,
                Result.NO_JOINT_STATES,
                f"no {p.joint_states_topic} with all of {self.all_joints} within "
                f"{p.joint_state_timeout} s",
            )
        while (
            p.require_program_running
            and None in self.program_running.values()
            and time.monotonic() < deadline
        ):
            await self._sleep_wall(0.05)  # the latched state arrives right after discovery
        if (failure := self._program_stopped(during=False)) is not None:
            return self._finish(goal_handle, *failure)
        offset = np.abs(traj.q[0] - self._q())
        if offset.max() > p.start_tolerance:
            j = int(offset.argmax())
            return self._finish(
                goal_handle,
                Result.START_STATE_MISMATCH,
                f"{self.all_joints[j]} is {offset[j]:.3f} rad from the "
                f"trajectory's first point (tolerance {p.start_tolerance})",
            )
        if isinstance(plan, dict):  # asynchronous: each arm's stages on its own driver
            tolerances = (path_tol, goal_tol, goal_time_tol)
            failure = self._program_stopped(during=False)
            if failure is None:
                failure = await AsyncRun(self, goal_handle, traj, events, plan, tolerances).run()
            if failure is not None:
                code, message = failure
                return self._finish(goal_handle, code, message, canceled=code == Result.CANCELED)
            plan = []
        for index, segment in enumerate(plan):
            failure = self._program_stopped(during=False)
            if failure is None:
                failure = await self._actuate(goal_handle, [events[k] for k in segment.events])
            if failure is None and segment.motion is not None:
                failure = await self._follow(
                    goal_handle, segment, traj.duration, path_tol, goal_tol, goal_time_tol
                )
            if failure is not None:
                code, message = failure
                if code != Result.CANCELED and len(plan) > 1:
                    message = f"segment {index + 1}/{len(plan)}: {message}"
                return self._finish(goal_handle, code, message, canceled=code == Result.CANCELED)
        goal_handle.publish_feedback(
            ExecuteDualArmMotion.Feedback(
                progress=1.0,
                time_from_start=traj.duration,
                max_tracking_error=float(np.abs(traj.q[-1] - self._q()).max()),
                left_speed_scaling=self.scaling["left"],
                right_speed_scaling=self.scaling["right"],
            )
        )
        return self._finish(goal_handle, Result.SUCCESSFUL, "")

    def _feedback(self, goal_handle, time_from_start: float, traj) -> None:
        """Progress of an asynchronous goal: the plan time both arms have reached."""
        k = int(np.clip(np.searchsorted(traj.t, time_from_start), 0, len(traj.t) - 1))
        goal_handle.publish_feedback(
            ExecuteDualArmMotion.Feedback(
                progress=min(1.0, time_from_start / max(traj.duration, 1e-9)),
                time_from_start=time_from_start,
                max_tracking_error=float(np.abs(traj.q[k] - self._q()).max()),
                left_speed_scaling=self.scaling["left"],
                right_speed_scaling=self.scaling["right"],
            )
        )

    def _program_stopped(self, *, during: bool) -> tuple[int, str] | None:
        """PROGRAM_NOT_RUNNING when a driver's robot program is not running.

        Before a segment nothing is sent; ``during`` a segment both arms are told to
        stop (the driver stops its own arm already; the other must not go on alone).
        """
        if not self.params.require_program_running:
            return None
        for arm, running in self.program_running.items():
            if running:
                continue
            topic = self.params.topic(arm, "program_running_topic")
            if during:
                self._stop()
                return (
                    Result.PROGRAM_NOT_RUNNING,
                    f"{arm} robot program stopped during the motion ({topic} false): both "
                    "arms told to stop",
                )
            state = "false" if running is False else "never received"
            return (
                Result.PROGRAM_NOT_RUNNING,
                f"{arm} robot program is not running ({topic} {state}): start the External "
                "Control program on the pendant; nothing was sent",
            )
        return None

    @staticmethod
    def _not_moved(measured_q: np.ndarray, traj) -> str:
        """A hint for a failure where the arms never left the segment's first point."""
        if np.abs(measured_q - traj.q[0]).max() >= 1e-3:
            return ""
        return (
            "; the arms have not moved: the driver did not execute the trajectory "
            "(rejected it, or its controller is not running — see the driver's log)"
        )

    def _silent(self) -> tuple[int, str] | None:
        """NO_JOINT_STATES (arms stopped) when /joint_states stopped arriving mid-goal."""
        quiet = time.monotonic() - self.state_wall
        if quiet > self.params.joint_state_timeout:
            self._stop()
            return (
                Result.NO_JOINT_STATES,
                f"/joint_states stopped arriving {quiet:.1f} s ago during the motion "
                "(is the driver running?)",
            )
        return None

    def _canceled(self, goal_handle) -> tuple[int, str] | None:
        if goal_handle.is_cancel_requested:
            self._stop()
            return Result.CANCELED, "canceled"
        return None

    async def _actuate(self, goal_handle, events) -> tuple[int, str] | None:
        """Command each gripper of ``events`` (arms at rest) and confirm it settled.

        Confirmed from the finger joint on /joint_states, timed by its stamps: once the
        finger is at the command, or has moved and stopped (or ``gripper_timeout``
        passed), an open must be at the commanded travel and a close must have stopped
        short of it (on the object).
        """
        if not events:
            return None
        commanded = {e.arm: self._command_gripper(e) for e in events}
        t0 = self.state_stamp
        watches = self._finger_watches(commanded)
        while True:
            await self._sleep_wall(self.params.monitor_period)  # a stalled /clock must not stall it
            failure = (
                self._canceled(goal_handle) or self._silent() or self._program_stopped(during=True)
            )
            if failure is not None:
                return failure
            if self._grippers_settled(watches, self.state_stamp - t0):
                break
        for e in events:
            if (failure := self._gripper_failure(e, commanded[e.arm])) is not None:
                self._stop()
                return failure
        return None

    def _command_gripper(self, e) -> float:
        """Publish a gripper event's command; returns the commanded finger travel [m]."""
        p = self.params
        opening = e.opening - (p.close_squeeze if e.action == GripperEvent.CLOSE else 0)
        travel = finger_travel(opening, p.gripper_max_opening, p.gripper_joint_range)
        self.grippers[e.arm].publish(Float64MultiArray(data=[travel]))
        return travel

    def _finger_watches(
        self, commanded: dict[str, float], *, window: float | None = None
    ) -> dict[str, FingerWatch]:
        """A settle watch per commanded arm that has a finger joint on /joint_states."""
        p = self.params
        return {
            arm: FingerWatch(
                travel,
                self.state[self.finger_joint[arm]][0],
                window=p.gripper_settle_window if window is None else window,
                motion=p.gripper_settle_motion,
            )
            for arm, travel in commanded.items()
            if self.finger_joint[arm] in self.state  # a driver without one: nothing to watch
        }

    def _grippers_settled(self, watches: dict[str, FingerWatch], elapsed: float) -> bool:
        """Whether the watched fingers are done, ``elapsed`` [s] after their command."""
        p = self.params
        settled = [
            w.update(elapsed, self.state[self.finger_joint[a]][0]) for a, w in watches.items()
        ]
        return elapsed >= p.gripper_timeout or (elapsed >= p.gripper_confirm_time and all(settled))

    def _gripper_failure(self, e, travel: float) -> tuple[int, str] | None:
        """GRIPPER_FAILED when a close found nothing or an open did not open (not stopped)."""
        measured = self.state.get(self.finger_joint[e.arm], (None, 0.0))[0]
        if measured is None:
            return None
        if e.action == GripperEvent.CLOSE and measured >= travel - 1e-3:
            return (
                Result.GRIPPER_FAILED,
                f"{e.arm} gripper closed on nothing (object {e.object_id} not between the fingers)",
            )
        if e.action == GripperEvent.OPEN and abs(measured - travel) > 0.003:
            return (
                Result.GRIPPER_FAILED,
                f"{e.arm} gripper did not open: finger at {measured:.4f} m, commanded "
                f"{travel:.4f} m",
            )
        return None

    async def _follow(
        self, goal_handle, segment, total: float, path_tol: float, goal_tol: float, goal_time_tol
    ) -> tuple[int, str] | None:
        """Send one segment to both drivers and follow it to its goal.

        One timeline for everything: the drivers' own clock, as stamped on /joint_states
        (the shim's ROS clock can lag it, e.g. a stale /clock at goal start).
        """
        p = self.params
        traj = segment.motion
        # The lead is wall time: a simulation running faster than real time shortens
        # it in its own seconds, and the messages still need their milliseconds.
        start = self.state_stamp + p.start_delay * self.clock_rate.rate()
        for arm, (joints, q, qd) in zip(
            self.arms, split(traj, list(self.joints.values())), strict=True
        ):
            self._send(arm, joints, q, qd, traj.t, start)
        clock = ScaledClock()  # trajectory time at the /joint_states stamps
        end_wait = None
        while True:
            await self._sleep_wall(p.monitor_period)  # a stalled /clock must not stall it
            failure = (
                self._canceled(goal_handle) or self._silent() or self._program_stopped(during=True)
            )
            if failure is not None:
                return failure
            now = self.state_stamp
            elapsed = clock.advance(now, start, min(self.scaling.values()))
            measured_q = self._q()
            if elapsed <= traj.duration:
                # Compare with where the arm should have been when it was measured: the
                # stamp is the driver's own time base, so latency does not count as error.
                error = np.abs(traj.at(elapsed) - measured_q)
                if elapsed > 0 and error.max() > path_tol:
                    j = int(error.argmax())
                    self._stop()
                    return (
                        Result.PATH_TOLERANCE_VIOLATED,
                        f"{self.all_joints[j]} is {error[j]:.3f} rad off the path at "
                        f"t={segment.t_offset + elapsed:.2f} s (tolerance {path_tol})"
                        + self._not_moved(measured_q, traj),
                    )
                goal_handle.publish_feedback(
                    ExecuteDualArmMotion.Feedback(
                        progress=min(1.0, (segment.t_offset + elapsed) / max(total, 1e-9)),
                        time_from_start=segment.t_offset + elapsed,
                        max_tracking_error=float(error.max()),
                        left_speed_scaling=self.scaling["left"],
                        right_speed_scaling=self.scaling["right"],
                    )
                )
                continue
            error = np.abs(traj.q[-1] - measured_q)
            if error.max() <= goal_tol:
                return None
            end_wait = now if end_wait is None else end_wait
            if now - end_wait > goal_time_tol:
                j = int(error.argmax())
                self._stop()
                return (
                    Result.GOAL_TOLERANCE_VIOLATED,
                    f"{self.all_joints[j]} is {error[j]:.3f} rad from the goal at "
                    f"t={segment.t_offset + traj.duration:.2f} s, {goal_time_tol} s after "
                    f"it was due (tolerance {goal_tol})" + self._not_moved(measured_q, traj),
                )


def main(args: list[str] | None = None) -> None:
    """Run the shim (exit 2 with one line on a bad parameter or cell file)."""
    node_parameters.run_node(UrDriverShimNode, MultiThreadedExecutor, args)


if __name__ == "__main__":
    main()
