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

import time
from dataclasses import dataclass

import numpy as np
import rclpy
from builtin_interfaces.msg import Duration, Time
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from sdar_interfaces.action import ExecuteDualArmMotion
from sdar_interfaces.msg import GripperEvent

from .execution import (
    ClockRate,
    FingerWatch,
    ScaledClock,
    check_trajectory,
    deceleration,
    finger_travel,
    segments,
    split,
)

Result = ExecuteDualArmMotion.Result
SUFFIXES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)


@dataclass(frozen=True, slots=True)
class ShimParams:
    """Parameters of the shim, read once at start-up."""

    prefixes: tuple[str, str]
    path_tolerance: float
    goal_tolerance: float
    goal_time_tolerance: float
    start_tolerance: float
    start_delay: float
    period: float
    max_opening: float
    finger_range: tuple[float, float]
    close_squeeze: float
    gripper_confirm_time: float
    gripper_settle_window: float
    gripper_settle_motion: float
    gripper_timeout: float
    stop_time: float
    joint_state_timeout: float


def declare_params(node: Node) -> ShimParams:
    """Declare every parameter with a descriptor and read them into a dataclass."""

    def declare(name, default, description, **extra):
        node.declare_parameter(name, default, ParameterDescriptor(description=description, **extra))
        return node.get_parameter(name).value

    string = {"type": ParameterType.PARAMETER_STRING}
    return ShimParams(
        prefixes=(
            str(declare("left_prefix", "left_", "tf_prefix of the left driver.", **string)),
            str(declare("right_prefix", "right_", "tf_prefix of the right driver.", **string)),
        ),
        path_tolerance=float(
            declare("path_tolerance", 0.15, "Largest |desired - actual| [rad] during the motion.")
        ),
        goal_tolerance=float(
            declare("goal_tolerance", 0.01, "Largest |goal - actual| [rad] at the end.")
        ),
        goal_time_tolerance=float(
            declare(
                "goal_time_tolerance",
                2.0,
                "Time [s] allowed after the nominal end to reach the goal.",
            )
        ),
        start_tolerance=float(
            declare(
                "start_tolerance",
                0.05,
                "Largest distance [rad] of the current state from the first point.",
            )
        ),
        start_delay=float(
            declare(
                "start_delay",
                0.5,
                "Lead of a trajectory's start stamp over the latest /joint_states [s, wall].",
            )
        ),
        period=float(declare("monitor_period", 0.02, "Monitoring period [s].")),
        max_opening=float(
            declare("gripper_max_opening", 0.085, "Gripper opening at finger position 0 [m].")
        ),
        finger_range=tuple(
            float(v)
            for v in declare("gripper_joint_range", [0.0, 0.0425], "Finger joint range [m].")
        ),
        close_squeeze=float(
            declare(
                "close_squeeze", 0.01, "How much narrower than the object a close is commanded [m]."
            )
        ),
        gripper_confirm_time=float(
            declare(
                "gripper_confirm_time",
                0.3,
                "Least time [s, driver clock] after a gripper command before it is checked.",
            )
        ),
        gripper_settle_window=float(
            declare(
                "gripper_settle_window",
                0.2,
                "A finger is settled when it moved less than gripper_settle_motion "
                "over this window [s].",
            )
        ),
        gripper_settle_motion=float(
            declare("gripper_settle_motion", 0.0005, "See gripper_settle_window [m].")
        ),
        gripper_timeout=float(
            declare(
                "gripper_timeout",
                3.0,
                "Longest wait [s, driver clock] for a gripper to settle before it is checked.",
            )
        ),
        stop_time=float(declare("stop_time", 0.3, "Deceleration time of a stop [s].")),
        joint_state_timeout=float(
            declare(
                "joint_state_timeout",
                5.0,
                "How long a goal waits for /joint_states before failing [s, wall].",
            )
        ),
    )


class UrDriverShimNode(Node):
    """Action server in front of two UR drivers."""

    def __init__(self) -> None:
        super().__init__("ur_driver_shim")
        self.params = declare_params(self)
        self.arms = dict(zip(("left", "right"), self.params.prefixes, strict=True))
        self.joints = {arm: [f"{p}{s}" for s in SUFFIXES] for arm, p in self.arms.items()}
        self.all_joints = self.joints["left"] + self.joints["right"]
        self.finger_joint = {arm: f"{p}gripper_finger_joint" for arm, p in self.arms.items()}
        group = ReentrantCallbackGroup()
        self.state: dict[str, tuple[float, float]] = {}
        self.have_state = False
        self.state_stamp = 0.0  # [s] header stamp of the latest /joint_states
        self.clock_rate = ClockRate()  # driver seconds per wall second (1 on a robot)
        self.state_wall = time.monotonic()  # [s, wall] when the latest /joint_states came
        self.scaling = dict.fromkeys(self.arms, 1.0)
        # One at a time and in order: concurrent callbacks would mix positions and
        # stamps of different measurements.
        self.create_subscription(
            JointState,
            "/joint_states",
            self._on_joints,
            10,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self.jtc, self.grippers = {}, {}
        for arm, p in self.arms.items():
            self.jtc[arm] = self.create_publisher(
                JointTrajectory, f"/{p}scaled_joint_trajectory_controller/joint_trajectory", 10
            )
            self.grippers[arm] = self.create_publisher(
                Float64MultiArray, f"/{p}gripper_position_controller/commands", 10
            )
            self.create_subscription(
                Float64,
                f"/{p}speed_scaling_state_broadcaster/speed_scaling",
                lambda m, a=arm: self.scaling.__setitem__(a, float(m.data)),
                10,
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
        self.get_logger().info(f"driver shim ready on /sdar/execute_motion for {self.arms}")

    def _on_joints(self, msg: JointState) -> None:
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if stamp < self.state_stamp - 1.0:
            self.get_logger().warning(
                f"/joint_states went back {self.state_stamp - stamp:.1f} s (driver or "
                "simulation restarted): following the new time base"
            )
        elif stamp < self.state_stamp:
            return  # an older measurement delivered late
        velocities = (
            list(msg.velocity) if len(msg.velocity) == len(msg.name) else [0.0] * len(msg.name)
        )
        for name, q, v in zip(msg.name, msg.position, velocities, strict=False):
            self.state[name] = (float(q), float(v))
        self.have_state = all(j in self.state for j in self.all_joints)
        self.state_stamp = stamp
        self.state_wall = time.monotonic()
        self.clock_rate.add(self.state_wall, stamp)

    def _q(self) -> np.ndarray:
        return np.array([self.state[j][0] for j in self.all_joints])

    def _qd(self) -> np.ndarray:
        return np.array([self.state[j][1] for j in self.all_joints])

    async def _sleep(self, seconds: float) -> None:
        future = Future()
        timer = self.create_timer(seconds, lambda: future.done() or future.set_result(True))
        try:
            await future
        finally:
            self.destroy_timer(timer)

    async def _sleep_wall(self, seconds: float) -> None:
        """Sleep on the wall clock (the sim clock may not be running yet)."""
        from rclpy.clock import Clock, ClockType

        future = Future()
        timer = self.create_timer(
            seconds,
            lambda: future.done() or future.set_result(True),
            clock=Clock(clock_type=ClockType.STEADY_TIME),
        )
        try:
            await future
        finally:
            self.destroy_timer(timer)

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
        goal = goal_handle.request
        p = self.params
        path_tol = goal.path_tolerance or p.path_tolerance
        goal_tol = goal.goal_tolerance or p.goal_tolerance
        goal_time_tol = goal.goal_time_tolerance or p.goal_time_tolerance
        jt = goal.motion.trajectory
        try:
            traj = check_trajectory(
                jt.joint_names,
                [pt.time_from_start.sec + 1e-9 * pt.time_from_start.nanosec for pt in jt.points],
                [list(pt.positions) for pt in jt.points],
                [list(pt.velocities) for pt in jt.points]
                if all(len(pt.velocities) == len(jt.joint_names) for pt in jt.points)
                else None,
                self.all_joints,
            )
        except ValueError as err:
            code = Result.INVALID_JOINTS if "invalid joints" in str(err) else Result.INVALID_GOAL
            return self._finish(goal_handle, code, str(err))
        events = list(goal.motion.gripper_events)
        try:
            plan = segments(
                traj, [e.time_from_start.sec + 1e-9 * e.time_from_start.nanosec for e in events]
            )
        except ValueError as err:
            return self._finish(goal_handle, Result.INVALID_GOAL, str(err))
        for e in events:
            if e.arm not in self.arms or e.action not in (GripperEvent.OPEN, GripperEvent.CLOSE):
                return self._finish(
                    goal_handle,
                    Result.INVALID_GOAL,
                    f"gripper event for arm {e.arm!r} action {e.action!r}: arms are "
                    f"{list(self.arms)}, actions {GripperEvent.OPEN!r}/{GripperEvent.CLOSE!r}",
                )
            if not (np.isfinite(e.opening) and 0.0 <= e.opening <= p.max_opening):
                return self._finish(
                    goal_handle,
                    Result.INVALID_GOAL,
                    f"gripper event opening {e.opening} m is outside 0..{p.max_opening} m",
                )
        waited = 0.0
        while not self.have_state and waited < p.joint_state_timeout:
            await self._sleep_wall(0.05)
            waited += 0.05
        if not self.have_state:
            return self._finish(
                goal_handle,
                Result.NO_JOINT_STATES,
                f"no /joint_states with all of {self.all_joints} within {p.joint_state_timeout} s",
            )
        offset = np.abs(traj.q[0] - self._q())
        if offset.max() > p.start_tolerance:
            j = int(offset.argmax())
            return self._finish(
                goal_handle,
                Result.START_STATE_MISMATCH,
                f"{self.all_joints[j]} is {offset[j]:.3f} rad from the "
                f"trajectory's first point (tolerance {p.start_tolerance})",
            )
        for index, segment in enumerate(plan):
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
        p = self.params
        if not events:
            return None
        commanded = {}
        for e in events:
            opening = e.opening - (p.close_squeeze if e.action == GripperEvent.CLOSE else 0)
            commanded[e.arm] = finger_travel(opening, p.max_opening, p.finger_range)
            self.grippers[e.arm].publish(Float64MultiArray(data=[commanded[e.arm]]))
        t0 = self.state_stamp
        watches = {
            arm: FingerWatch(
                travel,
                self.state[self.finger_joint[arm]][0],
                window=p.gripper_settle_window,
                motion=p.gripper_settle_motion,
            )
            for arm, travel in commanded.items()
            if self.finger_joint[arm] in self.state  # a driver without one: nothing to watch
        }
        while True:
            await self._sleep_wall(p.period)  # a stalled /clock must not stall the watch
            if (failure := self._canceled(goal_handle) or self._silent()) is not None:
                return failure
            now = self.state_stamp - t0
            settled = [
                w.update(now, self.state[self.finger_joint[a]][0]) for a, w in watches.items()
            ]
            if now >= p.gripper_timeout or (now >= p.gripper_confirm_time and all(settled)):
                break
        for e in events:
            measured = self.state.get(self.finger_joint[e.arm], (None, 0.0))[0]
            travel = commanded[e.arm]
            if measured is None:
                continue
            if e.action == GripperEvent.CLOSE and measured >= travel - 1e-3:
                self._stop()
                return (
                    Result.GRIPPER_FAILED,
                    f"{e.arm} gripper closed on nothing (object {e.object_id} not "
                    "between the fingers)",
                )
            if e.action == GripperEvent.OPEN and abs(measured - travel) > 0.003:
                self._stop()
                return (
                    Result.GRIPPER_FAILED,
                    f"{e.arm} gripper did not open: finger at {measured:.4f} m, "
                    f"commanded {travel:.4f} m",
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
            await self._sleep_wall(p.period)  # a stalled /clock must not stall the watch
            if (failure := self._canceled(goal_handle) or self._silent()) is not None:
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
    """Run the shim."""
    rclpy.init(args=args)
    node = None
    try:
        node = UrDriverShimNode()
        executor = MultiThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
