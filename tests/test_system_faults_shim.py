"""System faults: ur_driver_shim_node on the simulated drivers, bad goals and driver faults.

One sim bridge and one shim serve every case of this module. Each case sends a bad goal
(or injects a fault), asserts the documented result code and a message naming the
offending point, joint, value or goal, and then sends a good goal — a short motion from
where the arms are — which must succeed.
"""

from __future__ import annotations

import math
import time

import pytest
from builtin_interfaces.msg import Duration
from harness import (
    DISCOVERY_SETTLE,
    NODE_START_TIMEOUT,
    SERVICE_CALL_TIMEOUT,
    Launcher,
    call_service,
    get_parameters,
    send_goal,
    set_parameters,
    spin_until,
    spin_while,
)
from helpers import REPO
from rclpy.action import ActionClient
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from sdar_interfaces.action import ExecuteDualArmMotion
from sdar_interfaces.msg import DualArmMotion, GripperEvent
from sdar_interfaces.srv import SetProgramRunning, SetSpeedScaling

pytestmark = pytest.mark.system

Result = ExecuteDualArmMotion.Result
SUFFIXES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
JOINTS = [f"{arm}_{s}" for arm in ("left", "right") for s in SUFFIXES]
GOAL_TIMEOUT = 60.0


class Cell:
    """The module's processes and the test client's view of the drivers."""

    def __init__(self, node, bridge, shim) -> None:
        self.node, self.bridge, self.shim = node, bridge, shim
        self.joints: JointState | None = None
        self.scaling: dict[str, float] = {}
        # Depth 1: what is taken is the newest measurement, never one queued earlier.
        node.create_subscription(JointState, "/joint_states", self._on_joints, 1)
        self.client = ActionClient(node, ExecuteDualArmMotion, "/sdar/execute_motion")
        assert self.client.wait_for_server(timeout_sec=NODE_START_TIMEOUT)
        spin_while(node, lambda: True, DISCOVERY_SETTLE)
        node.create_subscription(
            Float64,
            "/left_speed_scaling_state_broadcaster/speed_scaling",
            lambda m: self.scaling.__setitem__("left", m.data),
            10,
        )
        self.sign = 1.0

    def _on_joints(self, msg: JointState) -> None:
        self.joints = msg

    def q(self) -> list[float]:
        """The 12 arm joint positions now."""
        self.joints = None
        assert spin_while(self.node, lambda: self.joints is None, NODE_START_TIMEOUT)
        by_name = dict(zip(self.joints.name, self.joints.position, strict=True))
        return [by_name[j] for j in JOINTS]

    def execute(self, goal, timeout: float = GOAL_TIMEOUT, feedback=None):
        """Send ``goal`` on the module's client and wait for its result."""
        handle = spin_until(
            self.node,
            self.client.send_goal_async(goal, feedback_callback=feedback),
            SERVICE_CALL_TIMEOUT,
        )
        assert handle.accepted
        return spin_until(self.node, handle.get_result_async(), timeout).result

    def good(self) -> None:
        """A short good motion succeeds: the shim still answers and drives the arms."""
        self.sign = -self.sign
        result = self.execute(goal_from(small_motion(self.q(), 0.02 * self.sign, 0.3)))
        assert result.error_code == Result.SUCCESSFUL, result.error_string
        assert self.shim.alive() and self.bridge.alive()


def _duration(t: float) -> Duration:
    ns = round(t * 1e9)
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def small_motion(q0: list[float], delta: float, duration: float) -> DualArmMotion:
    """Every joint from ``q0`` by ``delta`` [rad] over ``duration`` [s], rest to rest."""
    times = [0.0, 0.5 * duration, duration]
    mid = [v + 0.5 * delta for v in q0]
    end = [v + delta for v in q0]
    peak = 1.5 * delta / duration
    points = [
        JointTrajectoryPoint(positions=list(p), velocities=list(v), time_from_start=_duration(t))
        for p, v, t in zip(
            (q0, mid, end), ([0.0] * 12, [peak] * 12, [0.0] * 12), times, strict=True
        )
    ]
    motion = DualArmMotion()
    motion.trajectory = JointTrajectory(joint_names=list(JOINTS), points=points)
    return motion


def goal_from(motion: DualArmMotion, **fields) -> ExecuteDualArmMotion.Goal:
    return ExecuteDualArmMotion.Goal(motion=motion, **fields)


@pytest.fixture(scope="module")
def cell(tmp_path_factory, ros_context):
    import rclpy

    launcher = Launcher(tmp_path_factory.mktemp("shim_faults"))
    bridge = launcher.start(
        "sdar_sim_bridge",
        "sim_bridge_node",
        instance_file=str(REPO / "config" / "instances" / "running_example.yaml"),
        real_time_factor=1.0,
        state_rate=125.0,
    )
    shim = launcher.start("sdar_ur_driver_shim", "ur_driver_shim_node", use_sim_time=True)
    node = rclpy.create_node(f"faults_shim_client_{time.monotonic_ns()}", context=ros_context)
    try:
        cell = Cell(node, bridge, shim)
        yield cell
        cell.client.destroy()
    finally:
        node.destroy_node()
        launcher.stop()


def _set_point(motion: DualArmMotion, k: int, **fields) -> DualArmMotion:
    point = motion.trajectory.points[k]
    for name, value in fields.items():
        setattr(point, name, value)
    return motion


def _with_joint(values: list[float], j: int, value: float) -> list[float]:
    out = list(values)
    out[j] = value
    return out


def _bad_velocity(q):  # the 18.8 rad/s of the issue, on left_elbow_joint
    m = small_motion(q, 0.03, 0.6)
    return _set_point(
        m, 1, velocities=_with_joint(list(m.trajectory.points[1].velocities), 2, 18.8)
    )


def _bad_position(q):
    m = small_motion(q, 0.0, 0.6)
    m.trajectory.points[2].positions = _with_joint(list(m.trajectory.points[2].positions), 8, 3.5)
    return m


def _bad_acceleration(q):
    m = small_motion(q, 0.03, 0.6)
    for point in m.trajectory.points:
        point.accelerations = [0.0] * 12
    m.trajectory.points[1].accelerations = _with_joint([0.0] * 12, 9, 80.0)
    return m


def _implied_velocity(q):
    m = small_motion(q, 0.0, 0.6)
    for point in m.trajectory.points:
        point.velocities = []
    m.trajectory.points[1].positions = _with_joint(list(q), 0, q[0] + 2.0)
    return m


def _nan_position(q):
    m = small_motion(q, 0.03, 0.6)
    return _set_point(
        m, 1, positions=_with_joint(list(m.trajectory.points[1].positions), 4, math.nan)
    )


def _inf_velocity(q):
    m = small_motion(q, 0.03, 0.6)
    return _set_point(m, 1, velocities=_with_joint([0.0] * 12, 7, math.inf))


def _nan_acceleration(q):
    m = small_motion(q, 0.03, 0.6)
    for point in m.trajectory.points:
        point.accelerations = [0.0] * 12
    m.trajectory.points[2].accelerations = _with_joint([0.0] * 12, 3, math.nan)
    return m


def _partial_velocities(q):
    return _set_point(small_motion(q, 0.03, 0.6), 1, velocities=[])


def _short_point(q):
    m = small_motion(q, 0.03, 0.6)
    return _set_point(m, 1, positions=list(m.trajectory.points[1].positions)[:11])


def _short_velocities(q):
    return _set_point(small_motion(q, 0.03, 0.6), 2, velocities=[0.0] * 5)


def _empty(q):
    m = small_motion(q, 0.0, 0.6)
    m.trajectory.points = []
    return m


def _time_backwards(q):
    return _set_point(small_motion(q, 0.03, 0.6), 2, time_from_start=_duration(0.1))


def _renamed_joints(q):
    m = small_motion(q, 0.03, 0.6)
    m.trajectory.joint_names = [n.replace("left_", "l_") for n in JOINTS]
    return m


def _eleven_joints(q):
    m = small_motion(q, 0.03, 0.6)
    m.trajectory.joint_names = JOINTS[:11]
    for point in m.trajectory.points:
        point.positions = list(point.positions)[:11]
        point.velocities = list(point.velocities)[:11]
    return m


def _event(q, **fields):
    m = small_motion(q, 0.0, 0.6)
    event = GripperEvent(
        time_from_start=_duration(0.0), arm="left", action=GripperEvent.OPEN, opening=0.08
    )
    for name, value in fields.items():
        setattr(event, name, value)
    m.gripper_events = [event]
    return m


def _far_start(q):
    m = small_motion(q, 0.0, 0.6)
    for point in m.trajectory.points:
        point.positions = _with_joint(list(point.positions), 6, q[6] + 0.3)
    return m


BAD_GOALS = [
    ("velocity-beyond-limit", _bad_velocity, {}, Result.INVALID_GOAL,
     ["point 1", "left_elbow_joint", "18.800"]),
    ("position-beyond-limit", _bad_position, {}, Result.INVALID_GOAL,
     ["point 2", "right_elbow_joint", "3.5000"]),
    ("acceleration-beyond-limit", _bad_acceleration, {}, Result.INVALID_GOAL,
     ["point 1", "right_wrist_1_joint", "acceleration 80.000"]),
    ("implied-velocity-beyond-limit", _implied_velocity, {}, Result.INVALID_GOAL,
     ["points 0-1", "left_shoulder_pan_joint", "beyond"]),
    ("nan-position", _nan_position, {}, Result.INVALID_GOAL,
     ["point 1", "left_wrist_2_joint", "non-finite"]),
    ("inf-velocity", _inf_velocity, {}, Result.INVALID_GOAL,
     ["point 1", "right_shoulder_lift_joint", "non-finite"]),
    ("nan-acceleration", _nan_acceleration, {}, Result.INVALID_GOAL,
     ["point 2", "left_wrist_1_joint", "non-finite"]),
    ("partial-velocities", _partial_velocities, {}, Result.INVALID_GOAL,
     ["point 1", "velocities on some points only"]),
    ("point-with-11-positions", _short_point, {}, Result.INVALID_GOAL,
     ["point 1 has 11 positions, expected 12"]),
    ("point-with-5-velocities", _short_velocities, {}, Result.INVALID_GOAL,
     ["point 2 has 5 velocities"]),
    ("empty-trajectory", _empty, {}, Result.INVALID_GOAL, ["empty trajectory"]),
    ("time-going-backwards", _time_backwards, {}, Result.INVALID_GOAL,
     ["point 2", "increase strictly"]),
    ("renamed-joints", _renamed_joints, {}, Result.INVALID_JOINTS,
     ["invalid joints", "l_shoulder_pan_joint"]),
    ("eleven-joints", _eleven_joints, {}, Result.INVALID_JOINTS, ["invalid joints"]),
    ("gripper-opening-nan", lambda q: _event(q, opening=math.nan), {}, Result.INVALID_GOAL,
     ["gripper event 0", "opening nan"]),
    ("gripper-unknown-arm", lambda q: _event(q, arm="middle"), {}, Result.INVALID_GOAL,
     ["gripper event 0", "'middle'"]),
    ("gripper-unknown-action", lambda q: _event(q, action=7), {}, Result.INVALID_GOAL,
     ["gripper event 0", "action 7"]),
    ("gripper-event-after-the-motion",
     lambda q: _event(q, time_from_start=_duration(5.0)), {}, Result.INVALID_GOAL,
     ["gripper event 0", "outside the motion"]),
    ("goal-path-tolerance-nan", lambda q: small_motion(q, 0.03, 0.6),
     {"path_tolerance": math.nan}, Result.INVALID_GOAL, ["path_tolerance nan"]),
    ("goal-tolerance-negative", lambda q: small_motion(q, 0.03, 0.6),
     {"goal_tolerance": -0.1}, Result.INVALID_GOAL, ["goal_tolerance -0.1"]),
    ("start-far-from-the-arms", _far_start, {}, Result.START_STATE_MISMATCH,
     ["right_shoulder_pan_joint", "0.300 rad"]),
]  # fmt: skip


@pytest.mark.parametrize(
    ("make", "fields", "code", "words"),
    [case[1:] for case in BAD_GOALS],
    ids=[case[0] for case in BAD_GOALS],
)
def test_bad_goal_is_refused_with_its_code(cell, make, fields, code, words):
    before = cell.q()
    result = cell.execute(goal_from(make(before), **fields))
    assert result.error_code == code, result.error_string
    for word in words:
        assert word in result.error_string, result.error_string
    moved = max(abs(a - b) for a, b in zip(before, cell.q(), strict=True))
    assert moved < 0.005, "a refused goal moved the arms"
    cell.good()


def test_second_goal_while_one_runs_is_busy_naming_the_active_goal(cell):
    first_client, first = send_goal(
        cell.node,
        ExecuteDualArmMotion,
        "/sdar/execute_motion",
        goal_from(small_motion(cell.q(), 0.05, 3.0)),
    )
    try:
        assert first.accepted
        second = cell.execute(goal_from(small_motion(cell.q(), 0.05, 1.0)))
        assert second.error_code == Result.BUSY, second.error_string
        active = bytes(first.goal_id.uuid).hex()[:8]
        assert f"goal {active} is executing" in second.error_string
        outcome = spin_until(cell.node, first.get_result_async(), GOAL_TIMEOUT).result
        assert outcome.error_code == Result.SUCCESSFUL, outcome.error_string
    finally:
        first_client.destroy()
    cell.good()


def _program(cell, arm: str, running: bool) -> None:
    res = call_service(
        cell.node,
        SetProgramRunning,
        "/sdar/sim/set_program_running",
        SetProgramRunning.Request(arm=arm, running=running),
    )
    assert res.success, res.message


def test_no_segment_starts_while_a_robot_program_is_stopped(cell):
    _program(cell, "right", False)
    # The latched False must reach the shim before the goal: sent at once, under the
    # suite's load the shim could still start and then stop "during the motion" (seen
    # once, 2026-12-25; the rerun's report named it).
    spin_while(cell.node, lambda: True, 1.0)
    try:
        before = cell.q()
        result = cell.execute(goal_from(small_motion(before, 0.03, 0.6)))
        assert result.error_code == Result.PROGRAM_NOT_RUNNING, result.error_string
        assert "right robot program is not running" in result.error_string
        assert "/right_io_and_status_controller/robot_program_running" in result.error_string
        assert max(abs(a - b) for a, b in zip(before, cell.q(), strict=True)) < 0.005
    finally:
        _program(cell, "right", True)
    spin_while(cell.node, lambda: True, 0.3)  # the latched True reaches the shim
    cell.good()


def test_a_robot_program_stopping_mid_motion_fails_the_goal(cell):
    client, handle = send_goal(
        cell.node,
        ExecuteDualArmMotion,
        "/sdar/execute_motion",
        goal_from(small_motion(cell.q(), 0.1, 4.0)),
    )
    try:
        assert handle.accepted
        spin_while(cell.node, lambda: True, 1.5)
        _program(cell, "left", False)
        result = spin_until(cell.node, handle.get_result_async(), GOAL_TIMEOUT).result
    finally:
        client.destroy()
        _program(cell, "left", True)
    assert result.error_code == Result.PROGRAM_NOT_RUNNING, result.error_string
    assert "left robot program stopped during the motion" in result.error_string
    spin_while(cell.node, lambda: True, 0.5)
    cell.good()


def test_speed_scaling_is_published_in_percent_and_followed_as_a_factor(cell):
    res = call_service(
        cell.node,
        SetSpeedScaling,
        "/sdar/sim/set_speed_scaling",
        SetSpeedScaling.Request(arm="left", factor=0.5),
    )
    assert res.success, res.message
    try:
        assert spin_while(cell.node, lambda: cell.scaling.get("left") != 50.0, 10.0)
        feedback: list = []
        result = cell.execute(
            goal_from(small_motion(cell.q(), 0.03, 0.6)),
            feedback=lambda f: feedback.append(f.feedback),
        )
        assert result.error_code == Result.SUCCESSFUL, result.error_string
        assert any(f.left_speed_scaling == pytest.approx(0.5) for f in feedback)
    finally:
        call_service(
            cell.node,
            SetSpeedScaling,
            "/sdar/sim/set_speed_scaling",
            SetSpeedScaling.Request(arm="left", factor=1.0),
        )
    cell.good()


PARAMETER_CHANGES = [
    ("path-tolerance-applied", {"path_tolerance": 0.2}, True, ""),
    ("path-tolerance-negative-refused", {"path_tolerance": -1.0}, False,
     "path_tolerance out of range Min: 0.0, Max: 3.2, value: -1.0"),
    ("goal-tolerance-nan-refused", {"goal_tolerance": math.nan}, False,
     "goal_tolerance out of range Min: 0.0, Max: 1.0, value: nan"),
    ("gripper-range-reversed-refused", {"gripper_joint_range": [0.04, 0.0]}, False,
     "expected low < high"),
    ("prefix-read-only-refused", {"left_prefix": "l_"}, False,
     "read-only parameter: left_prefix"),
    ("topic-read-only-refused", {"left_trajectory_topic": "/x"}, False,
     "read-only parameter: left_trajectory_topic"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("values", "applied", "reason"),
    [case[1:] for case in PARAMETER_CHANGES],
    ids=[case[0] for case in PARAMETER_CHANGES],
)
def test_run_time_parameter_changes_are_applied_or_refused(cell, values, applied, reason):
    name = next(iter(values))
    before = get_parameters(cell.node, "/ur_driver_shim", [name])[0]
    (result,) = set_parameters(cell.node, "/ur_driver_shim", values)
    assert result.successful == applied, result.reason
    assert reason in result.reason
    after = get_parameters(cell.node, "/ur_driver_shim", [name])[0]
    if applied:
        assert after == pytest.approx(values[name])
        set_parameters(cell.node, "/ur_driver_shim", {name: before})
    else:
        assert after == before or (isinstance(before, float) and math.isnan(before))
    cell.good()
