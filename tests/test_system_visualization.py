"""System tests: what RViz and Foxglove see — /robot_description, /tf, /tf_static, markers.

The nodes run as separate processes (the installed executables); the test talks to them
over DDS and checks every link's frame against the planner's own kinematics.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from harness import NODE_START_TIMEOUT, PROCESS_EXIT_TIMEOUT, spin_while
from helpers import REPO
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sdar_description.cell import load_cell
from sdar_description.cell_state import CellState
from sdar_description.kinematic_tree import build_tree
from sdar_description.urdf import tree_to_urdf
from sdar_motion_planner.ur_kinematics import DH, forward_kinematics
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from sdar_description import gripper as gripper_model

pytestmark = pytest.mark.system

LATCHED = QoSProfile(
    depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE
)
# The floor: every frame consistent with the planner's FK to 1e-6 m.
FK_TOLERANCE = 1e-6


@pytest.fixture(scope="module")
def cell():
    return load_cell(REPO / "config" / "cell.yaml")


def _matrix(tf) -> np.ndarray:
    t, r = tf.translation, tf.rotation
    m = np.eye(4)
    m[:3, :3] = pin.Quaternion(r.w, r.x, r.y, r.z).toRotationMatrix()
    m[:3, 3] = [t.x, t.y, t.z]
    return m


def _compose(edges: dict[str, tuple[str, np.ndarray]], root: str) -> dict[str, np.ndarray]:
    """Every frame's pose in ``root`` from child → (parent, parent_T_child) edges."""
    poses = {root: np.eye(4)}

    def pose(frame: str, depth: int = 0) -> np.ndarray:
        if frame not in poses:
            assert depth < 100, f"TF loop at {frame}"
            assert frame in edges, f"no transform reaches {frame} from {root}"
            parent, local = edges[frame]
            poses[frame] = pose(parent, depth + 1) @ local
        return poses[frame]

    for child in edges:
        pose(child)
    return poses


def test_description_and_tf_of_every_link_match_the_planners_fk(launch, client_node, cell):
    launch("sdar_description", "cell_state_publisher", publish_frequency=1000.0)
    got: dict = {"tf": []}
    client_node.create_subscription(
        String, "/robot_description", lambda m: got.__setitem__("urdf", m.data), LATCHED
    )
    client_node.create_subscription(
        TFMessage, "/tf_static", lambda m: got.__setitem__("static", m), LATCHED
    )
    client_node.create_subscription(TFMessage, "/tf", lambda m: got["tf"].append(m), 50)
    pub = client_node.create_publisher(JointState, "/joint_states", 10)

    rng = np.random.default_rng(11)
    q = rng.uniform(-np.pi, np.pi, 12)
    travel = {"left": 0.012, "right": 0.031}  # pad travel [m] from open
    msg = JointState(name=[*cell.joint_names(), *cell.gripper_joint_names()])
    msg.position = [*map(float, q), travel["left"], travel["right"]]
    msg.header.stamp.sec = 42

    def waiting() -> bool:
        # A new stamp each time (1 ms on): the node publishes /tf for each, so one sent
        # before this test's subscription matched is not the only one.
        msg.header.stamp.nanosec = (msg.header.stamp.nanosec + 1_000_000) % 1_000_000_000
        pub.publish(msg)
        return not ("urdf" in got and "static" in got and any(m.transforms for m in got["tf"]))

    assert spin_while(client_node, waiting, NODE_START_TIMEOUT), sorted(got)

    # /robot_description: the generated URDF with the manufacturers' meshes.
    robot = ET.fromstring(got["urdf"])
    urdf_links = {link.get("name") for link in robot.iter("link")}
    state = CellState(cell)
    assert urdf_links == set(state.links)
    meshes = [m.get("filename") for m in robot.iter("mesh")]
    assert meshes and all(f.startswith("package://sdar_description/meshes/") for f in meshes)

    # /tf_static + /tf: one tree from `table` reaching every link.
    edges = {}
    for t in got["static"].transforms:
        edges[t.child_frame_id] = (t.header.frame_id, _matrix(t.transform))
    tf = next(m for m in got["tf"] if m.transforms)
    assert all(t.header.stamp.sec == 42 for t in tf.transforms)
    for t in tf.transforms:
        edges[t.child_frame_id] = (t.header.frame_id, _matrix(t.transform))
    poses = _compose(edges, "table")
    assert set(poses) == set(state.links)

    # The planner's FK: Pinocchio on the planning model (arm links, flange, tool0, TCP) and
    # the DH chain from the plan file's bases; the 2F-85 links as the collision scene places
    # them on tool0 (gripper linkage model at the knuckle of that opening).
    planning = pin.buildModelFromXML(
        tree_to_urdf(build_tree(cell, gripper_joints=False), cell.name, mesh_uri=None)
    )
    data = planning.createData()
    qp = pin.neutral(planning)
    for k, name in enumerate(cell.joint_names()):
        qp[planning.joints[planning.getJointId(name)].idx_q] = q[k]
    pin.framesForwardKinematics(planning, data, qp)
    checked = {"table"}
    for frame in planning.frames:
        if frame.type == pin.BODY and frame.name in poses:
            err = np.abs(poses[frame.name] - data.oMf[planning.getFrameId(frame.name)].homogeneous)
            assert err.max() < FK_TOLERANCE, frame.name
            checked.add(frame.name)
    dh = DH(cell.dh_d, cell.dh_a, cell.dh_alpha)
    for k, arm in enumerate(cell.arms):
        tool0 = cell.bases[arm] @ forward_kinematics(dh, q[6 * k : 6 * k + 6])
        assert np.abs(poses[f"{arm}_tool0"] - tool0).max() < FK_TOLERANCE
        knuckle = gripper_model.knuckle_at(
            cell.gripper.raw, cell.gripper.max_opening - 2 * travel[arm]
        )
        for link, pose in gripper_model.link_poses(cell.gripper.raw, knuckle).items():
            assert np.abs(poses[f"{arm}_{link}"] - tool0 @ pose).max() < FK_TOLERANCE, link
            checked.add(f"{arm}_{link}")
    assert checked == set(state.links)


def _start_planner_node(launch, tmp_path, executable_name: str, module: str, **params):
    """An sdar_motion_planner node: the installed executable, or its module from source while
    the package's setup.py does not install it yet."""
    from harness import executable

    if executable("sdar_motion_planner", executable_name).exists():
        return launch("sdar_motion_planner", executable_name, **params)
    args = [sys.executable, "-m", f"sdar_motion_planner.{module}", "--ros-args"]
    for key, value in params.items():
        args += ["-p", f"{key}:={value}"]
    env = os.environ.copy()
    env["PYTHONPATH"] = os.pathsep.join(
        [
            str(REPO / "sdar_motion_planner"),
            str(REPO / "sdar_task_planner"),
            str(REPO / "sdar_description"),
            env.get("PYTHONPATH", ""),
        ]
    )
    log = open(tmp_path / f"{executable_name}.log", "w")
    proc = subprocess.Popen(
        args, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True
    )
    _FROM_SOURCE.append(proc)
    return proc


# Nodes started from source (not through `launch`, which stops its own): stopped after
# every test, also when it failed before its own stop. A recorder left over from a
# failed start kept running in a ROS domain later tests reused and answered their
# "is the recorder subscribed?" checks before their own recorder was up.
_FROM_SOURCE: list[subprocess.Popen] = []


@pytest.fixture(autouse=True)
def _stop_nodes_from_source():
    yield
    while _FROM_SOURCE:
        _stop(_FROM_SOURCE.pop())


def _stop(proc) -> None:
    if isinstance(proc, subprocess.Popen):
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(PROCESS_EXIT_TIMEOUT)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(PROCESS_EXIT_TIMEOUT)
    else:
        proc.stop()


def _start_markers_node(launch, tmp_path, **params):
    return _start_planner_node(launch, tmp_path, "scene_markers", "scene_markers_node", **params)


def test_markers_show_objects_goals_graph_and_the_planned_tcp_path(
    launch, client_node, cell, tmp_path
):
    from sdar_motion_planner.markers import arm_tcp_path
    from sdar_motion_planner.scene_drawing import dependency_edges, room_only_edges
    from sdar_task_planner.conversions import arrangement_to_msg
    from sdar_task_planner.generators import generate
    from sdar_task_planner.grasp_constraints import GraspRoom
    from sdar_task_planner.instance_io import save_instance
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from visualization_msgs.msg import Marker, MarkerArray

    from sdar_interfaces.msg import Arrangement

    # Crowded enough for cycles and for grasp-room edges that are not footprint edges.
    instance = generate("M", 12, 1, cell.tabletop)
    path = tmp_path / "instance.yaml"
    save_instance(instance, path)
    proc = _start_markers_node(launch, tmp_path, instance_file=str(path), rate=20.0)
    try:
        got: dict = {}
        client_node.create_subscription(
            MarkerArray, "/sdar/markers", lambda m: got.__setitem__("markers", m), 10
        )
        objects_pub = client_node.create_publisher(Arrangement, "/sdar/objects", 10)
        traj_pub = client_node.create_publisher(
            JointTrajectory, "/left_scaled_joint_trajectory_controller/joint_trajectory", 10
        )
        arrangement = arrangement_to_msg(instance.objects, instance.start)
        home = cell.home_q[:6]
        traj = JointTrajectory(joint_names=cell.joint_names("left"))
        for k in range(5):
            traj.points.append(JointTrajectoryPoint(positions=[*map(float, home + 0.05 * k)]))

        def has_path() -> bool:
            objects_pub.publish(arrangement)
            traj_pub.publish(traj)
            m = got.get("markers")
            return not (m and any(x.ns == "tcp_paths" for x in m.markers))

        assert spin_while(client_node, has_path, NODE_START_TIMEOUT), "no /sdar/markers"
        markers = got["markers"].markers
        assert markers[0].action == Marker.DELETEALL
        counts: dict[str, int] = {}
        for m in markers[1:]:
            assert m.header.frame_id == "table"
            counts[m.ns] = counts.get(m.ns, 0) + 1
        n = len(instance.objects)
        # The graph SDAR-T plans with: the cell's clearance, grasp-room edges of its gripper,
        # "at the goal" within the execution tolerance (the node's defaults).
        graph, cycles = dependency_edges(
            instance.objects,
            instance.start,
            instance.goal,
            margin=cell.tabletop.clearance,
            grasp_room=GraspRoom(cell),
            position_tol=0.01,
            angle_tol=0.05,
        )
        assert cycles, "the instance has cycles"
        assert counts["objects"] == n and counts["object_labels"] == n
        assert counts["goals"] == n and counts["goal_labels"] == n
        assert counts["graph_footprint"] == len(graph.edges())
        room = room_only_edges(graph)
        assert room, "the instance has grasp-room edges"
        assert counts["graph_room"] == counts["graph_room_heads"] == len(room)
        assert counts["tcp_paths"] == 1
        tcp = next(m for m in markers if m.ns == "tcp_paths")
        # Each segment sent is appended to the step's path (the test sent this one repeatedly).
        assert len(tcp.points) % 5 == 0 and len(tcp.points) >= 5
        q = np.array([p.positions for p in traj.points])
        expected = arm_tcp_path(cell, "left", q)
        got_points = np.array([[p.x, p.y, p.z] for p in tcp.points[:5]])
        assert np.abs(got_points - expected).max() < FK_TOLERANCE
    finally:
        _stop(proc)


def test_a_live_run_is_recorded_to_mcap_and_reads_back(launch, client_node, cell, tmp_path):
    """What `make demo` records: the nodes' topics over DDS into one MCAP file."""
    from action_msgs.msg import GoalStatus, GoalStatusArray
    from helpers import running_example
    from sdar_motion_planner.recording import TOPICS, summarize
    from sdar_task_planner.conversions import arrangement_to_msg
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from visualization_msgs.msg import MarkerArray

    from sdar_interfaces.action import Rearrange
    from sdar_interfaces.msg import Arrangement

    instance = running_example()
    out = tmp_path / "run.mcap"
    goal_dir = tmp_path / "goals"
    recorder = _start_planner_node(
        launch, tmp_path, "recorder", "recorder_node", output=str(out), goal_dir=str(goal_dir)
    )
    launch("sdar_description", "cell_state_publisher", publish_frequency=1000.0)
    path = REPO / "config" / "instances" / "running_example.yaml"
    markers = _start_markers_node(launch, tmp_path, instance_file=str(path), rate=20.0)
    try:
        js_pub = client_node.create_publisher(JointState, "/joint_states", 10)
        objects_pub = client_node.create_publisher(Arrangement, "/sdar/objects", 10)
        traj_pub = client_node.create_publisher(
            JointTrajectory, "/right_scaled_joint_trajectory_controller/joint_trajectory", 10
        )
        seen: dict = {"tf": 0, "markers": 0}
        client_node.create_subscription(
            TFMessage, "/tf", lambda m: seen.__setitem__("tf", seen["tf"] + 1), 50
        )
        # The recording must hold markers too: go on only once scene_markers publishes
        # (on a loaded two-worker run it came up after the rest had been recorded).
        client_node.create_subscription(
            MarkerArray,
            "/sdar/markers",
            lambda m: seen.__setitem__("markers", seen["markers"] + 1),
            10,
        )
        msg = JointState(name=[*cell.joint_names(), *cell.gripper_joint_names()])
        msg.position = [*map(float, cell.home_q), 0.0, 0.0]
        traj = JointTrajectory(joint_names=cell.joint_names("right"))
        traj.points = [JointTrajectoryPoint(positions=[*map(float, cell.home_q[6:])])] * 2
        arrangement = arrangement_to_msg(instance.objects, instance.start)
        sent = {"k": 0, "since": None}

        def running() -> bool:
            sent["k"] += 1
            msg.header.stamp.sec = sent["k"]
            js_pub.publish(msg)
            objects_pub.publish(arrangement)
            if sent["k"] % 10 == 0:
                traj_pub.publish(traj)
            # Count from when the recorder subscribes to every topic counted below (on a
            # loaded run it came up on /tf_static long before /tf: 2 of 30 recorded).
            recording = all(
                any(
                    i.node_name == "recorder"
                    for i in client_node.get_subscriptions_info_by_topic(t)
                )
                for t in ("/tf_static", "/tf", "/joint_states", "/sdar/objects", "/sdar/markers")
            )
            if not recording:
                sent["k"], sent["since"] = 0, None
                seen["tf"] = seen["markers"] = 0
                return True
            # This node sees the recorder's subscriptions before every publisher has
            # matched them (a loaded run once recorded no /tf while this node got its 30,
            # and again with 3 s of margin on a two-worker run): go on for 8 s after they
            # appear.
            sent["since"] = sent["since"] or time.monotonic()
            return (
                seen["tf"] < 30
                or sent["k"] < 60
                or seen["markers"] < 2
                or time.monotonic() - sent["since"] < 8.0
            )

        assert spin_while(client_node, running, NODE_START_TIMEOUT), seen

        # Two Rearrange goals as the action server reports them: one executes, one only plans.
        status_pub = client_node.create_publisher(
            GoalStatusArray, "/sdar/rearrange/_action/status", 10
        )
        feedback_pub = client_node.create_publisher(
            Rearrange.Impl.FeedbackMessage, "/sdar/rearrange/_action/feedback", 10
        )
        executed, planned = bytes(range(16)), bytes(range(16, 32))

        def status(code_executed: int, code_planned: int) -> GoalStatusArray:
            out = GoalStatusArray()
            for uuid, code in ((executed, code_executed), (planned, code_planned)):
                s = GoalStatus(status=code)
                s.goal_info.goal_id.uuid = list(uuid)
                out.status_list.append(s)
            return out

        fb = Rearrange.Impl.FeedbackMessage()
        fb.goal_id.uuid = list(executed)
        fb.feedback.phase = Rearrange.Feedback.EXECUTING
        ticks = {"k": 0}

        def goals_running() -> bool:
            ticks["k"] += 1
            status_pub.publish(status(GoalStatus.STATUS_EXECUTING, GoalStatus.STATUS_EXECUTING))
            feedback_pub.publish(fb)
            js_pub.publish(msg)
            return ticks["k"] < 40

        spin_while(client_node, goals_running, NODE_START_TIMEOUT)
        done = status(GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_SUCCEEDED)
        goal_file = goal_dir / f"rearrange-{executed.hex()[:8]}.mcap"
        planned_file = goal_dir / f"rearrange-{planned.hex()[:8]}.mcap"
        assert goal_file.exists() and planned_file.exists(), "no recording per active goal"

        def finishing() -> bool:
            status_pub.publish(done)
            return (
                not goal_file.exists()
                or (goal_dir / f"rearrange-{planned.hex()[:8]}.mcap").exists()
            )

        spin_while(client_node, finishing, 5.0)
    finally:
        _stop(markers)
        _stop(recorder)  # SIGINT: the recorder finishes the file
    per_goal = summarize(goal_file)
    assert per_goal.counts["/sdar/rearrange/_action/feedback"] >= 1
    assert per_goal.counts["/robot_description"] == 1 and per_goal.counts["/joint_states"] > 0
    assert sorted(p.name for p in goal_dir.iterdir()) == [goal_file.name]  # PLAN_ONLY: none
    summary = summarize(out)
    assert set(summary.counts) <= set(TOPICS)
    for topic in (
        "/robot_description",
        "/tf_static",
        "/tf",
        "/joint_states",
        "/sdar/objects",
        "/sdar/markers",
        "/right_scaled_joint_trajectory_controller/joint_trajectory",
    ):
        assert summary.counts.get(topic, 0) > 0, (topic, summary.counts)
    assert summary.counts["/robot_description"] == 1 and summary.counts["/tf_static"] == 1
    assert summary.counts["/tf"] >= 30
    assert 0.0 < summary.duration_s < 120.0


# A demo-sized run that fits the system-test budget on a loaded 2-core machine: one
# synchronous step (10 s of motion). The 4-object instances take 28-38 s of motion; with the
# simulation slowed by the load that made the demo run 2 min and more.
DEMO_INSTANCE = {"SDAR_DEMO_CATEGORY": "S", "SDAR_DEMO_OBJECTS": "2", "SDAR_DEMO_SEED": "2"}
DEMO_TIMEOUT = 240.0  # [s] the whole demo, start-up to summary.json
# Topics published all the time while the cell runs: the recording has them over the whole run.
CONTINUOUS_TOPICS = ("/joint_states", "/tf", "/sdar/objects", "/sdar/markers")


def _run_demo(out, log_path) -> int:
    """tools/demo.py on the small instance into ``out``; its exit code."""
    env = dict(os.environ, SDAR_DEMO_OUT=str(out), SDAR_DEMO_FRAMES="0", **DEMO_INSTANCE)
    with open(log_path, "w") as log:
        proc = subprocess.Popen(
            [sys.executable, str(REPO / "tools" / "demo.py")],
            stdout=log,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
        )
        try:
            return proc.wait(DEMO_TIMEOUT)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGINT)  # the demo stops its nodes on the way out
            proc.wait(PROCESS_EXIT_TIMEOUT * 3)
            pytest.fail(f"the demo took longer than {DEMO_TIMEOUT} s:\n{log_path.read_text()}")


def test_the_demo_records_its_run_to_mcap_and_reads_it_back(cell, tmp_path):
    """`make demo` leaves run.mcap: every topic of the run, over the run's whole time."""
    import json

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from sdar_motion_planner.recording import TOPICS, summarize

    out = tmp_path / "demo"
    log_path = tmp_path / "demo.log"
    code = _run_demo(out, log_path)
    log = log_path.read_text()
    assert (out / "summary.json").exists(), log
    demo = json.loads((out / "summary.json").read_text())
    recording = demo["recording"]
    assert recording is not None and recording["finished"], log  # SIGINT finished the file
    summary = summarize(out / "run.mcap")
    assert recording["topics"] == dict(sorted(summary.counts.items()))
    assert (recording["start_ns"], recording["end_ns"]) == (summary.start_ns, summary.end_ns)

    # Every topic, the latched ones once (one publisher each).
    for topic in TOPICS:
        assert summary.counts.get(topic, 0) > 0, (topic, summary.counts)
    assert summary.counts["/robot_description"] == summary.counts["/tf_static"] == 1
    steps = len(json.loads((out / "plan.json").read_text())["steps"])
    assert steps >= 1, log
    for arm in cell.arms:  # every step sends each arm's segments to its driver
        topic = f"/{arm}_scaled_joint_trajectory_controller/joint_trajectory"
        assert summary.counts[topic] >= steps, (topic, summary.counts)
    assert summary.counts["/sdar/rearrange/_action/feedback"] >= 2 * steps  # phases per step

    # The recording covers the run: the continuous topics from before the goal was sent
    # until after its result came (log times are the recorder's wall clock).
    assert summary.start_ns <= demo["goal_sent_ns"] < demo["result_ns"] <= summary.end_ns
    reader = make_reader(open(out / "run.mcap", "rb"), decoder_factories=[DecoderFactory()])
    first: dict[str, int] = {}
    last: dict = {}
    topics = [*CONTINUOUS_TOPICS, "/tf_static"]
    for _, channel, message, decoded in reader.iter_decoded_messages(topics=topics):
        first.setdefault(channel.topic, message.log_time)
        last[channel.topic] = (message.log_time, decoded)
    for topic in CONTINUOUS_TOPICS:
        assert first[topic] <= demo["goal_sent_ns"], topic
        assert last[topic][0] >= demo["result_ns"], topic
    # ... and what they hold: every link of the cell on /tf_static + /tf, the objects and
    # their markers.
    frames = {"table"} | {
        t.child_frame_id for topic in ("/tf_static", "/tf") for t in last[topic][1].transforms
    }
    assert frames == set(CellState(cell).links)
    objects = last["/sdar/objects"][1].objects
    assert len(objects) == int(DEMO_INSTANCE["SDAR_DEMO_OBJECTS"])
    namespaces = {m.ns for m in last["/sdar/markers"][1].markers}
    assert {"objects", "object_labels", "goals", "goal_labels"} <= namespaces

    # The dependency-graph pictures of the executed plan, as `sdar plan --figures` writes them.
    assert demo["figures"] == ["figures/graph_start.png"] + [
        f"figures/step_{k:03d}.png" for k in range(steps)
    ]
    assert all((out / f).stat().st_size > 0 for f in demo["figures"])
    # The exit code says whether every object reached its goal. Not required here: this is the
    # recording's test (the end-to-end tests are the planner's and the execution's), and under
    # load the shim's path check has aborted this small run too (see the README).
    assert code == (0 if demo["success"] else 1), log
