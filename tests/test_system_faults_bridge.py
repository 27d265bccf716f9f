"""System faults: sim_bridge_node refuses bad services, commands and parameters.

One bridge serves the module. Each case asserts the refusal and a message (or log line)
naming the offending item, then a good request must be answered (a good scene load, a
speed scaling change, or a trajectory that moves the arm).
"""

from __future__ import annotations

import math
import time

import pytest
from builtin_interfaces.msg import Duration
from harness import (
    NODE_START_TIMEOUT,
    Launcher,
    call_service,
    set_parameters,
    spin_while,
)
from helpers import REPO, running_example
from rosgraph_msgs.msg import Clock
from sdar_description.mjcf import TIMESTEP
from sdar_task_planner.conversions import arrangement_to_msg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from sdar_interfaces.srv import (
    LoadArrangement,
    ResetSimulation,
    SetProgramRunning,
    SetSpeedScaling,
    StepSimulation,
)

pytestmark = pytest.mark.system

LEFT = [
    f"left_{j}"
    for j in (
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    )
]
RTF = 1.0


class Bridge:
    def __init__(self, node, proc) -> None:
        self.node, self.proc = node, proc
        self.joints: JointState | None = None
        self.clock: float | None = None
        node.create_subscription(JointState, "/joint_states", self._on_joints, 1)
        node.create_subscription(
            Clock,
            "/clock",
            lambda m: setattr(self, "clock", m.clock.sec + 1e-9 * m.clock.nanosec),
            1,
        )
        self.trajectory = node.create_publisher(
            JointTrajectory, "/left_scaled_joint_trajectory_controller/joint_trajectory", 10
        )
        self.gripper = node.create_publisher(
            Float64MultiArray, "/left_gripper_position_controller/commands", 10
        )
        assert spin_while(
            node,
            lambda: self.trajectory.get_subscription_count() == 0 or self.joints is None,
            NODE_START_TIMEOUT,
        )

    def _on_joints(self, msg: JointState) -> None:
        self.joints = msg

    def left_q(self) -> list[float]:
        self.joints = None
        assert spin_while(self.node, lambda: self.joints is None, NODE_START_TIMEOUT)
        by_name = dict(zip(self.joints.name, self.joints.position, strict=True))
        return [by_name[j] for j in LEFT]

    def settled_left_q(self, timeout: float = 10.0) -> list[float]:
        """The left arm's joints once it has stopped moving (< 0.2 mrad in 0.2 s)."""
        end = time.monotonic() + timeout
        q = self.left_q()
        while time.monotonic() < end:
            spin_while(self.node, lambda: True, 0.2)
            again = self.left_q()
            if max(abs(a - b) for a, b in zip(q, again, strict=True)) < 2e-4:
                return again
            q = again
        raise AssertionError(f"the left arm did not come to rest within {timeout} s")

    def call(self, srv, name, request, attempts=2):
        return call_service(self.node, srv, name, request, attempts=attempts)

    def good(self) -> None:
        """A good request is still answered, and the process is up."""
        res = self.call(
            SetSpeedScaling,
            "/sdar/sim/set_speed_scaling",
            SetSpeedScaling.Request(arm="left", factor=1.0),
        )
        assert res.success, res.message
        assert self.proc.alive()

    def wait_log(self, text: str, timeout: float = 10.0) -> None:
        assert spin_while(self.node, lambda: text not in self.proc.log(), timeout), text


@pytest.fixture(scope="module")
def bridge(tmp_path_factory, ros_context):
    import rclpy

    launcher = Launcher(tmp_path_factory.mktemp("bridge_faults"))
    proc = launcher.start(
        "sdar_sim_bridge",
        "sim_bridge_node",
        instance_file=str(REPO / "config" / "instances" / "running_example.yaml"),
        real_time_factor=RTF,
        state_rate=125.0,
    )
    node = rclpy.create_node(f"faults_bridge_client_{time.monotonic_ns()}", context=ros_context)
    try:
        yield Bridge(node, proc)
    finally:
        node.destroy_node()
        launcher.stop()


def _scene():
    """The running example's start as a LoadArrangement request."""
    inst = running_example()
    return LoadArrangement.Request(arrangement=arrangement_to_msg(inst.objects, inst.start))


def _edit(fn):
    request = _scene()
    fn(request)
    return request


def _object(request, oid):
    return next(o for o in request.arrangement.objects if o.id == oid)


def _set(obj, **fields):
    for k, v in fields.items():
        setattr(obj, k, v)


def _pose(request, oid, **xyz):
    _set(_object(request, oid).pose, **xyz)


HOME = [2.6252, -2.2088, 2.0663, -1.4283, -1.5708, -2.0871] * 2


def _joint(j: int, value: float) -> list[float]:
    """HOME with joint ``j`` set to ``value``."""
    return [value if k == j else v for k, v in enumerate(HOME)]


LOADS = [
    ("load-nan-pose", lambda r: _pose(r, 3, x=math.nan), ["object 3", "non-finite pose"]),
    ("load-inf-size", lambda r: _set(_object(r, 2), size=[math.inf, 0.04, 0.06]),
     ["object 2", "non-finite size"]),
    ("load-overlapping-objects", lambda r: _pose(r, 1, x=-0.15, y=0.15),
     ["objects 0 and 1 overlap"]),
    ("load-object-off-the-table", lambda r: _pose(r, 8, x=0.6),
     ["object 8 lies outside the workspace"]),
    ("load-duplicate-ids", lambda r: _set(r.arrangement.objects[1], id=0),
     ["duplicate object id 0"]),
    ("load-foreign-frame", lambda r: setattr(r.arrangement.header, "frame_id", "world"),
     ["frame_id is 'world'", "'table'"]),
    ("load-unknown-shape", lambda r: _set(_object(r, 4), shape=9), ["object 4", "shape code 9"]),
    ("load-nan-joint", lambda r: setattr(r, "joint_positions", _joint(4, math.nan)),
     ["left_wrist_2_joint is non-finite"]),
    ("load-joint-beyond-limit", lambda r: setattr(r, "joint_positions", _joint(8, 3.6)),
     ["right_elbow_joint = 3.6000 rad is outside its limits"]),
    ("load-eleven-joints", lambda r: setattr(r, "joint_positions", HOME[:11]),
     ["12 values, got 11"]),
]  # fmt: skip


@pytest.mark.parametrize(("edit", "words"), [c[1:] for c in LOADS], ids=[c[0] for c in LOADS])
def test_bad_scene_load_is_refused(bridge, edit, words):
    res = bridge.call(LoadArrangement, "/sdar/sim/load_arrangement", _edit(edit))
    assert not res.success
    for word in words:
        assert word in res.message, res.message
    good = bridge.call(LoadArrangement, "/sdar/sim/load_arrangement", _scene())
    assert good.success, good.message
    bridge.good()


def _move(**poses):
    inst = running_example()
    chosen = {int(k[1:]): v for k, v in poses.items()}
    msg = arrangement_to_msg(inst.objects, {i: inst.start[i] for i in chosen})
    for obj in msg.objects:
        _set(obj.pose, **chosen[obj.id])
    return LoadArrangement.Request(arrangement=msg)


def _move_unknown():
    request = _move(o7={"x": -0.15})
    request.arrangement.objects[0].id = 42
    return request


def _move_with_joints():
    request = _move(o7={"x": -0.15})
    request.joint_positions = HOME
    return request


MOVES = [
    ("move-unknown-object", _move_unknown, ["unknown object id 42"]),
    ("move-onto-another-object", lambda: _move(o7={"x": 0.15, "y": -0.15}),
     ["objects 7 and 8 overlap"]),
    ("move-off-the-table", lambda: _move(o7={"y": -0.5}), ["object 7 lies outside"]),
    ("move-nan-pose", lambda: _move(o7={"theta": math.inf}), ["object 7", "non-finite"]),
    ("move-with-joint-positions", _move_with_joints, ["leave joint_positions empty"]),
]  # fmt: skip


@pytest.mark.parametrize(("make", "words"), [c[1:] for c in MOVES], ids=[c[0] for c in MOVES])
def test_bad_object_move_is_refused(bridge, make, words):
    res = bridge.call(LoadArrangement, "/sdar/sim/move_objects", make())
    assert not res.success
    for word in words:
        assert word in res.message, res.message
    good = bridge.call(LoadArrangement, "/sdar/sim/move_objects", _move(o7={"x": -0.14}))
    assert good.success, good.message
    bridge.good()


STEPS = [
    ("step-unknown-command", StepSimulation.Request(command=7), ["unknown command 7"]),
    ("step-count-beyond-the-bound",
     StepSimulation.Request(command=StepSimulation.Request.STEP, steps=10_000_000),
     ["steps 10000000 is outside 1..250", "max_step_count"]),
    ("step-count-zero", StepSimulation.Request(command=StepSimulation.Request.STEP, steps=0),
     ["steps 0 is outside 1..250"]),
]  # fmt: skip


@pytest.mark.parametrize(("request_", "words"), [c[1:] for c in STEPS], ids=[c[0] for c in STEPS])
def test_bad_step_request_is_refused(bridge, request_, words):
    paused = bridge.call(
        StepSimulation,
        "/sdar/sim/step",
        StepSimulation.Request(command=StepSimulation.Request.PAUSE),
    )
    assert paused.success
    try:
        t0 = time.monotonic()
        res = bridge.call(StepSimulation, "/sdar/sim/step", request_, attempts=1)
        assert time.monotonic() - t0 < 5.0, "a refused request held the executor"
        assert not res.success
        for word in words:
            assert word in res.message, res.message
        stepped = bridge.call(
            StepSimulation,
            "/sdar/sim/step",
            StepSimulation.Request(command=StepSimulation.Request.STEP, steps=10),
            attempts=1,
        )
        assert stepped.success
        assert stepped.sim_time == pytest.approx(paused.sim_time + 10 * TIMESTEP)
    finally:
        bridge.call(
            StepSimulation,
            "/sdar/sim/step",
            StepSimulation.Request(command=StepSimulation.Request.RESUME),
        )
    bridge.good()


def test_step_while_running_is_refused(bridge):
    res = bridge.call(
        StepSimulation,
        "/sdar/sim/step",
        StepSimulation.Request(command=StepSimulation.Request.STEP, steps=5),
        attempts=1,
    )
    assert not res.success and "STEP needs a paused simulation" in res.message
    bridge.good()


SERVICES = [
    ("speed-scaling-above-one", SetSpeedScaling, "/sdar/sim/set_speed_scaling",
     SetSpeedScaling.Request(arm="left", factor=2.0), ["'left', 2.0"]),
    ("speed-scaling-unknown-arm", SetSpeedScaling, "/sdar/sim/set_speed_scaling",
     SetSpeedScaling.Request(arm="middle", factor=0.5), ["'middle'"]),
    ("program-running-unknown-arm", SetProgramRunning, "/sdar/sim/set_program_running",
     SetProgramRunning.Request(arm="middle", running=False), ["unknown arm 'middle'"]),
]  # fmt: skip


@pytest.mark.parametrize(
    ("srv", "name", "request_", "words"), [c[1:] for c in SERVICES], ids=[c[0] for c in SERVICES]
)
def test_bad_service_request_is_refused(bridge, srv, name, request_, words):
    res = bridge.call(srv, name, request_)
    assert not res.success
    for word in words:
        assert word in res.message, res.message
    bridge.good()


def _point(q, t, **fields):
    return JointTrajectoryPoint(positions=q, time_from_start=Duration(sec=t), **fields)


COMMANDS = [
    ("trajectory-nan-velocities",
     lambda q: JointTrajectory(joint_names=LEFT, points=[
         _point(q, 1, velocities=[math.nan] * 6)]), "point 0 has non-finite velocities"),
    ("trajectory-inf-accelerations",
     lambda q: JointTrajectory(joint_names=LEFT, points=[
         _point(q, 1, velocities=[0.0] * 6, accelerations=[math.inf] * 6)]),
     "point 0 has non-finite accelerations"),
    ("trajectory-nan-positions",
     lambda q: JointTrajectory(joint_names=LEFT, points=[_point([math.nan] * 6, 1)]),
     "point 0 has non-finite positions"),
    ("trajectory-partial-velocities",
     lambda q: JointTrajectory(joint_names=LEFT, points=[
         _point(q, 1, velocities=[0.0] * 6), _point(q, 2)]), "velocities on some points only"),
    ("gripper-command-nan", None, "gripper command rejected: expected one finger position"),
]  # fmt: skip


@pytest.mark.parametrize(("make", "log"), [c[1:] for c in COMMANDS], ids=[c[0] for c in COMMANDS])
def test_bad_command_is_rejected_and_logged(bridge, make, log):
    q = bridge.settled_left_q()  # the previous case's good trajectory may still be ending
    if make is None:
        bridge.gripper.publish(Float64MultiArray(data=[math.nan]))
    else:
        bridge.trajectory.publish(make(q))
    bridge.wait_log(log)
    assert max(abs(a - b) for a, b in zip(q, bridge.left_q(), strict=True)) < 0.005
    # A good trajectory still moves the arm.
    target = list(q)
    target[0] += 0.05
    bridge.trajectory.publish(
        JointTrajectory(
            joint_names=LEFT,
            points=[
                JointTrajectoryPoint(
                    positions=target,
                    velocities=[0.0] * 6,
                    time_from_start=Duration(nanosec=500_000_000),
                )
            ],
        )
    )
    assert spin_while(bridge.node, lambda: abs(bridge.left_q()[0] - target[0]) > 0.01, 15.0)
    bridge.good()


def _sim_rate(bridge, seconds: float = 1.5) -> float:
    """Simulated seconds per wall second over ``seconds`` of wall time."""
    spin_while(bridge.node, lambda: bridge.clock is None, NODE_START_TIMEOUT)
    t0, w0 = bridge.clock, time.monotonic()
    spin_while(bridge.node, lambda: time.monotonic() - w0 < seconds, seconds + 1.0)
    return (bridge.clock - t0) / (time.monotonic() - w0)


def test_reset_keeps_the_real_time_factor(bridge):
    spin_while(bridge.node, lambda: True, 2.0)  # some simulated time to catch up with
    res = bridge.call(ResetSimulation, "/sdar/sim/reset", ResetSimulation.Request())
    assert res.success, res.message
    rate = _sim_rate(bridge)
    assert rate < 1.5 * RTF, f"after reset the bridge ran at {rate:.1f}x real time"
    bridge.good()


PARAMETERS = [
    ("real-time-factor-negative-refused", {"real_time_factor": -1.0}, False,
     "real_time_factor out of range"),
    ("max-step-count-applied", {"max_step_count": 200}, True, ""),
    ("objects-rate-read-only-refused", {"objects_rate": 0.0}, False,
     "read-only parameter: objects_rate"),
    ("instance-file-read-only-refused", {"instance_file": "/x.yaml"}, False,
     "read-only parameter: instance_file"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("values", "applied", "reason"),
    [c[1:] for c in PARAMETERS],
    ids=[c[0] for c in PARAMETERS],
)
def test_run_time_parameter_changes_are_applied_or_refused(bridge, values, applied, reason):
    (result,) = set_parameters(bridge.node, "/sim_bridge", values)
    assert result.successful == applied, result.reason
    assert reason in result.reason
    if applied:
        (back,) = set_parameters(bridge.node, "/sim_bridge", {"max_step_count": 250})
        assert back.successful
    bridge.good()
