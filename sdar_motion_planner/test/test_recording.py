"""sdar record-plan: an offline plan becomes the MCAP recording a live run would leave."""

import math

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from sdar_motion_planner.markers import SceneState, scene_markers
from sdar_motion_planner.plan_playback import PlanPlayback
from sdar_motion_planner.plan_recording import record_plan
from sdar_motion_planner.recording import (
    FEEDBACK_TOPIC,
    TOPICS,
    message_definition,
    summarize,
)
from small_plans import STEP_DURATION, small_plan


@pytest.fixture(scope="module")
def plan(cell):
    return small_plan(cell)


def test_playback_holds_objects_between_close_and_open_and_places_them(cell, plan):
    instance, doc = plan
    pb = PlanPlayback(doc, instance, cell)
    assert pb.duration == pytest.approx(2 * STEP_DURATION)
    mid = pb.state_at(2.0)
    assert set(mid.held) == {0, 1} and mid.step == 0
    assert mid.finger_travel["left"] == pytest.approx(0.5 * (cell.gripper.max_opening - 0.04))
    # A held object rides rigidly on its TCP.
    tcp0 = pb.tcp_matrix("left", pb.q_at(1.0))
    tcp1 = pb.tcp_matrix("left", pb.q_at(2.0))
    obj0 = np.eye(4)
    obj0[:3, 3] = [*instance.start[0].as_list()[:2], 0.025]
    np.testing.assert_allclose(mid.held[0], tcp1 @ np.linalg.inv(tcp0) @ obj0, atol=1e-9)
    end = pb.state_at(pb.duration)
    assert not end.held
    for oid, goal in instance.goal.items():
        assert math.hypot(end.poses[oid].x - goal.x, end.poses[oid].y - goal.y) < 1e-12
    assert pb.buffers_until(0) == {0: pytest.approx(pb.buffers_until(0)[0])}
    assert pb.buffers_until(1) == {}


def test_markers_of_a_scene_cover_every_layer(cell, plan):
    instance, doc = plan
    pb = PlanPlayback(doc, instance, cell)
    state = SceneState(
        instance.objects,
        instance.start,
        instance.goal,
        buffers=pb.buffers_until(0),
        room_edges=((0, 2),),
        tcp_paths=pb.step_tcp_paths(0),
    )
    ns = {}
    for m in scene_markers(state):
        ns[m.ns] = ns.get(m.ns, 0) + 1
    n = len(instance.objects)
    assert ns["objects"] == ns["goals"] == ns["object_labels"] == n
    assert ns["graph_footprint"] == 2  # the swap: 0 → 1 and 1 → 0
    assert ns["graph_room"] == 1 and ns["buffers"] == 1 and ns["tcp_paths"] == 2


def test_message_definitions_carry_their_dependencies():
    text = message_definition("sdar_interfaces/msg/Arrangement")
    assert "MSG: sdar_interfaces/Object" in text and "MSG: geometry_msgs/Pose2D" in text
    assert "MSG: builtin_interfaces/Time" in text
    fb = message_definition("sdar_interfaces/action/Rearrange_FeedbackMessage")
    assert "MSG: unique_identifier_msgs/UUID" in fb and "uint32 step_index" in fb


def test_record_plan_writes_every_topic_and_reads_back(cell, plan, tmp_path):
    instance, doc = plan
    out = tmp_path / "run.mcap"
    start = 1_700_000_000_000_000_000
    summary = record_plan(doc, instance, cell, out, start_ns=start, state_rate=10.0)
    assert set(summary.counts) == set(TOPICS)
    duration = 2 * STEP_DURATION
    assert summary.counts["/joint_states"] == summary.counts["/tf"] == int(duration * 10) + 1
    assert summary.counts["/robot_description"] == summary.counts["/tf_static"] == 1
    assert summary.counts[FEEDBACK_TOPIC] == 2
    assert summary.counts["/left_scaled_joint_trajectory_controller/joint_trajectory"] == 2
    assert summary.start_ns == start
    assert summary.duration_s == pytest.approx(duration)
    assert summarize(out) == summary

    reader = make_reader(open(out, "rb"), decoder_factories=[DecoderFactory()])
    last = {}
    for _, channel, _, msg in reader.iter_decoded_messages(
        topics=["/sdar/objects", "/tf_static", "/joint_states"]
    ):
        last[channel.topic] = msg
    final = {o.id: o.pose for o in last["/sdar/objects"].objects}
    for oid, goal in instance.goal.items():
        assert math.hypot(final[oid].x - goal.x, final[oid].y - goal.y) < 1e-9
    assert {t.header.frame_id for t in last["/tf_static"].transforms} >= {"table"}
    assert list(last["/joint_states"].name[:12]) == cell.joint_names()


def test_record_plan_can_name_the_meshes_by_file_for_foxglove(cell, plan, tmp_path):
    instance, doc = plan
    out = tmp_path / "files.mcap"
    uri = f"file://{cell.mesh_dir}/"
    record_plan(
        doc, instance, cell, out, state_rate=1.0, objects_rate=1.0, marker_rate=1.0, mesh_uri=uri
    )
    reader = make_reader(open(out, "rb"), decoder_factories=[DecoderFactory()])
    _, _, _, msg = next(reader.iter_decoded_messages(topics=["/robot_description"]))
    assert f'filename="{uri}' in msg.data and "package://" not in msg.data
