"""scene_markers: /sdar/markers (visualization_msgs/MarkerArray, frame ``table``) of a live run.

Everything comes from topics the suite already has: the objects from ``/sdar/objects``, the
goal from ``/sdar/goal_arrangement`` (latched) or the ``instance_file`` parameter, the step and
its buffer assignments from the Rearrange action's feedback topic, and the planned TCP path of
each arm from the trajectories the shim sends to the drivers (accumulated over the step's
segments). The dependency graph is SDAR-T's for the arrangement seen: footprint edges with the
cell's table clearance and grasp-room edges from the cell's gripper, objects within the
execution tolerance of their goals counting as done. Drawing is :mod:`markers`; this node only
converts and publishes at ``rate`` (wall clock, so that a paused simulation still shows).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sdar_description.cell import load_cell
from sdar_description.config_paths import default_cell_file
from sdar_task_planner.arrangement import Pose2
from sdar_task_planner.conversions import arrangement_from_msg
from sdar_task_planner.grasp_constraints import GraspRoom
from sdar_task_planner.instance_io import load_instance
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from sdar_interfaces.action import Rearrange
from sdar_interfaces.msg import ArmTask, Arrangement

from .marker_conversions import marker_array
from .markers import SceneState, arm_tcp_path, scene_markers

LATCHED = QoSProfile(
    depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE
)
TRAJECTORY_TOPIC = "/{prefix}scaled_joint_trajectory_controller/joint_trajectory"
FEEDBACK_TOPIC = "/sdar/rearrange/_action/feedback"
GOAL_TOPIC = "/sdar/goal_arrangement"
# A buffered object counts as at its buffer once it moved this far [m] from where it was.
BUFFER_MOVE = 0.01


class SceneMarkersNode(Node):
    """Publishes the rearrangement's markers from the suite's own topics."""

    def __init__(self) -> None:
        super().__init__("scene_markers")
        p = self._read_parameters()
        self.cell = load_cell(Path(p["cell_file"] or default_cell_file()))
        self._grasp_room = GraspRoom(self.cell)
        self._position_tol = p["position_tolerance"]
        self._angle_tol = p["angle_tolerance"]
        self._objects: dict = {}
        self._poses: dict[int, Pose2] = {}
        self._goal: dict[int, Pose2] = {}
        if p["instance_file"]:
            instance = load_instance(p["instance_file"])
            self._objects.update(instance.objects)
            self._goal.update(instance.goal)
        self._step: int | None = None
        self._to_buffer: dict[int, Pose2] = {}  # id → pose when it was sent to a buffer
        self._buffers: dict[int, Pose2] = {}
        self._paths: dict[str, list[np.ndarray]] = {arm: [] for arm in self.cell.arms}
        self._joint_index = {arm: self.cell.joint_names(arm) for arm in self.cell.arms}

        self._pub = self.create_publisher(MarkerArray, "/sdar/markers", 10)
        self.create_subscription(Arrangement, "/sdar/objects", self._on_objects, 10)
        self.create_subscription(Arrangement, GOAL_TOPIC, self._on_goal, LATCHED)
        self.create_subscription(
            Rearrange.Impl.FeedbackMessage, FEEDBACK_TOPIC, self._on_feedback, 10
        )
        for arm in self.cell.arms:
            topic = TRAJECTORY_TOPIC.format(prefix=p[f"{arm}_prefix"])
            self.create_subscription(
                JointTrajectory, topic, lambda m, arm=arm: self._on_trajectory(arm, m), 10
            )
        # Stamps in ROS time (/clock with use_sim_time, like /tf); the rate on the wall clock.
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / p["rate"], self._publish, clock=wall)

    def _read_parameters(self) -> dict:
        def declare(name, default, description, **ranges):
            descriptor = ParameterDescriptor(description=description, read_only=True)
            if ranges:
                descriptor.floating_point_range = [FloatingPointRange(**ranges, step=0.0)]
            return self.declare_parameter(name, default, descriptor).value

        return {
            "cell_file": declare("cell_file", "", "Cell description; empty = installed default."),
            "instance_file": declare(
                "instance_file", "", "sdar-instance/1 whose goal is drawn; empty = from the topic."
            ),
            "rate": declare(
                "rate", 5.0, "/sdar/markers rate [Hz, wall].", from_value=0.1, to_value=100.0
            ),
            "position_tolerance": declare(
                "position_tolerance",
                0.01,
                "Distance [m] under which an object counts as at its goal (the task "
                "planner's execution_position_tolerance).",
                from_value=0.0,
                to_value=0.1,
            ),
            "angle_tolerance": declare(
                "angle_tolerance",
                0.05,
                "Yaw error [rad] under which an object counts as at its goal (the task "
                "planner's execution_angle_tolerance).",
                from_value=0.0,
                to_value=3.2,
            ),
            "left_prefix": declare("left_prefix", "left_", "tf_prefix of the left driver."),
            "right_prefix": declare("right_prefix", "right_", "tf_prefix of the right driver."),
        }

    def _on_objects(self, msg: Arrangement) -> None:
        try:
            objects, poses = arrangement_from_msg(msg, name="/sdar/objects")
        except ValueError as err:
            self.get_logger().warn(str(err), throttle_duration_sec=5.0)
            return
        self._objects.update(objects)
        self._poses = poses
        for oid, start in list(self._to_buffer.items()):
            now = poses.get(oid)
            if now is not None and np.hypot(now.x - start.x, now.y - start.y) > BUFFER_MOVE:
                self._buffers[oid] = now

    def _on_goal(self, msg: Arrangement) -> None:
        try:
            objects, goal = arrangement_from_msg(msg, name=GOAL_TOPIC)
        except ValueError as err:
            self.get_logger().warn(str(err))
            return
        self._objects.update(objects)
        self._goal = goal
        self._buffers.clear()

    def _on_feedback(self, msg) -> None:
        fb = msg.feedback
        if fb.step_index != self._step:
            self._step = fb.step_index
            for path in self._paths.values():
                path.clear()
            self._to_buffer.clear()
        for task in (fb.current_sub_task.left, fb.current_sub_task.right):
            if task.action == ArmTask.PICK_AND_PLACE and task.to_buffer:
                oid = int(task.object_id)
                if oid in self._poses and oid not in self._to_buffer:
                    self._to_buffer[oid] = self._poses[oid]

    def _on_trajectory(self, arm: str, msg: JointTrajectory) -> None:
        names = self._joint_index[arm]
        try:
            cols = [list(msg.joint_names).index(n) for n in names]
        except ValueError:
            return  # not this arm's joints; the driver rejects it too
        q = np.array([[pt.positions[c] for c in cols] for pt in msg.points if pt.positions])
        if len(q):
            self._paths[arm].append(arm_tcp_path(self.cell, arm, q))

    def _publish(self) -> None:
        if not self._objects:
            return
        for oid in [o for o in self._buffers if o in self._goal]:
            p, g = self._poses.get(oid), self._goal[oid]
            if p is not None and np.hypot(p.x - g.x, p.y - g.y) < BUFFER_MOVE:
                del self._buffers[oid]  # it left its buffer for its goal
        state = SceneState(
            objects=self._objects,
            poses=self._poses,
            goal={i: g for i, g in self._goal.items() if i in self._objects},
            buffers=dict(self._buffers),
            tcp_paths={a: np.concatenate(p) for a, p in self._paths.items() if p},
            margin=self.cell.tabletop.clearance,
            grasp_room=self._grasp_room,
            position_tol=self._position_tol,
            angle_tol=self._angle_tol,
        )
        try:
            specs = scene_markers(state)
        except (ValueError, KeyError) as err:  # an arrangement the grasp model cannot read
            self.get_logger().warn(f"grasp-room edges left out: {err}", throttle_duration_sec=5.0)
            specs = scene_markers(dataclasses.replace(state, grasp_room=None))
        self._pub.publish(marker_array(specs, self.get_clock().now().to_msg()))


def main(args: list[str] | None = None) -> None:
    """Run the node (exit 2 with one line on a bad cell or instance file)."""
    rclpy.init(args=args)
    node = None
    try:
        node = SceneMarkersNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, FileNotFoundError) as err:
        print(f"scene_markers: {err}", file=sys.stderr)
        sys.exit(2)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
