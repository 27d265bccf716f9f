"""Grasp room: the shared grasp set, the open-gripper test, and SDAR-T's grasp dependencies."""

from __future__ import annotations

import math
from pathlib import Path

import coal
import numpy as np
import pytest
from sdar_description.grasp_room import (
    _WRIST3_IN_TOOL0,
    GRASP_CLEARANCE,
    GraspDirection,
    _coal_primitive,
    _coal_tf,
    grasp_directions,
    grasp_openings,
    gripper_hits,
    pregrasp_opening,
    tool0_at_grasp,
)
from sdar_description.gripper import knuckle_at, link_poses
from sdar_task_planner.arrangement import Instance, ObjectSpec, Pose2, Shape
from sdar_task_planner.feasibility import InfeasibleError
from sdar_task_planner.grasp_constraints import analyse, check_grasp_room
from sdar_task_planner.progress import Measure, MoveRecord, ProgressMonitor
from sdar_task_planner.sdar_t import ArmState, TaskPlannerOptions, plan_next_step
from sdar_task_planner.task_only import plan_task_only

REPO = Path(__file__).resolve().parents[2]


def test_grasp_set_per_shape():
    box = grasp_directions("box", (0.04, 0.05, 0.05), max_width=0.08)
    assert [round(d.closing_angle, 6) for d in box] == [
        0.0,
        round(math.pi, 6),
        round(math.pi / 2, 6),
        round(1.5 * math.pi, 6),
    ]
    assert [d.width for d in box] == [0.04, 0.04, 0.05, 0.05]
    # A side wider than the gripper opens is not a grasp.
    assert {d.width for d in grasp_directions("box", (0.04, 0.1, 0.05), max_width=0.08)} == {0.04}
    assert len(grasp_directions("cylinder", (0.05, 0.05, 0.05), max_width=0.08)) == 8
    with pytest.raises(ValueError, match="'box' or 'cylinder'"):
        grasp_directions("sphere", (0.05, 0.05, 0.05), max_width=0.08)


def _reference_hits(
    cell, size, pose, direction, other_shape, other_size, other_pose, opening=None, clearance=0.0
) -> bool:
    """Every primitive against the neighbour with Coal, no filters, poses in the table frame.

    The fingers at ``opening`` [m]; by default at each of the grasp's two openings.
    """
    if opening is None:
        return any(
            _reference_hits(
                cell, size, pose, direction, other_shape, other_size, other_pose, o, clearance
            )
            for o in grasp_openings(cell, direction.width)
        )
    tool0 = tool0_at_grasp(cell, pose, size[2], direction)
    g = cell.gripper
    poses = link_poses(g.raw, knuckle_at(g.raw, opening))
    poses["wrist_3_link"] = _WRIST3_IN_TOOL0
    if other_shape == "cylinder":
        solid = coal.Cylinder(0.5 * other_size[0], other_size[2])
    else:
        solid = coal.Box(*other_size)
    c, s = math.cos(other_pose[2]), math.sin(other_pose[2])
    t = np.eye(4)
    t[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    t[:3, 3] = [other_pose[0], other_pose[1], 0.5 * other_size[2]]
    for link, pose_l in poses.items():
        for prim in cell.collision.get(link, ()):
            geom, local = _coal_primitive(np.asarray(prim, dtype=float))
            res, req = coal.CollisionResult(), coal.CollisionRequest()
            req.security_margin = clearance
            coal.collide(geom, _coal_tf(tool0 @ pose_l @ local), solid, _coal_tf(t), req, res)
            if res.isCollision():
                return True
    return False


def test_gripper_hits_matches_unfiltered_reference(cell):
    rng = np.random.default_rng(3)
    size = (0.04, 0.05, 0.045)
    pose = (0.1, -0.05, 0.4)
    directions = grasp_directions("box", size, max_width=cell.tabletop.max_grasp_width)
    hits = 0
    for _ in range(150):
        d = directions[int(rng.integers(len(directions)))]
        shape = "cylinder" if rng.random() < 0.5 else "box"
        h = float(rng.uniform(0.02, 0.09))
        other_size = (0.04, 0.04, h) if shape == "cylinder" else (0.035, 0.05, h)
        r = float(rng.uniform(0.035, 0.12))
        a = float(rng.uniform(0, 2 * math.pi))
        other = (pose[0] + r * math.cos(a), pose[1] + r * math.sin(a), float(rng.uniform(-3, 3)))
        fast = gripper_hits(
            cell,
            size=size,
            pose=pose,
            direction=d,
            other_shape=shape,
            other_size=other_size,
            other_pose=other,
        )
        assert fast == _reference_hits(cell, size, pose, d, shape, other_size, other)
        hits += fast
    assert 10 < hits < 140  # both outcomes exercised


def test_fingers_closed_on_the_object_need_room_too(cell):
    # Found on a TRLB disc table: two 56 mm discs 70 mm apart. Open to grasp, the fingers
    # closing at 135 deg keep the clearance from the neighbour; closed on the disc, the
    # 2F-85's inner knuckle comes within it (SDAR-M's held-object check, with the same
    # margin, refused the placing for 16 steps while SDAR-T counted the grasp as free).
    disc = (0.056, 0.056, 0.06)
    direction = GraspDirection(0.75 * math.pi, 0.056)
    a = -1.612213
    other = (0.07004 * math.cos(a), 0.07004 * math.sin(a), 0.0)
    args = (cell, disc, (0.0, 0.0, 0.0), direction, "cylinder", disc, other)
    opened, closed = grasp_openings(cell, direction.width)
    assert opened == pregrasp_opening(cell, 0.056) and closed == 0.056
    assert not _reference_hits(*args, opening=opened, clearance=GRASP_CLEARANCE)
    assert _reference_hits(*args, opening=closed, clearance=GRASP_CLEARANCE)
    assert gripper_hits(
        cell,
        size=disc,
        pose=(0.0, 0.0, 0.0),
        direction=direction,
        other_shape="cylinder",
        other_size=disc,
        other_pose=other,
        clearance=GRASP_CLEARANCE,
    )


def test_tall_neighbour_blocks_only_its_closing_side(cell):
    size = (0.04, 0.04, 0.045)
    tall = (0.04, 0.04, 0.066)
    along_x, along_y = GraspDirection(0.0, 0.04), GraspDirection(math.pi / 2, 0.04)
    common = {"size": size, "pose": (0.0, 0.0, 0.0), "other_shape": "box", "other_size": tall}
    assert gripper_hits(cell, direction=along_x, other_pose=(0.05, 0.0, 0.0), **common)
    assert not gripper_hits(cell, direction=along_y, other_pose=(0.05, 0.0, 0.0), **common)
    assert not gripper_hits(cell, direction=along_x, other_pose=(0.2, 0.0, 0.0), **common)


def _box(i: int, h: float = 0.06) -> ObjectSpec:
    return ObjectSpec(i, Shape.BOX, (0.04, 0.04, h))


def test_boxed_in_at_start_waits_for_its_neighbour(room, cell):
    # 0 has tall neighbours along both closing axes; 1 must move before 0 can be picked.
    objects = {0: _box(0, 0.045), 1: _box(1), 2: _box(2)}
    start = {0: Pose2(0.0, 0.0, 0.0), 1: Pose2(0.052, 0.0, 0.0), 2: Pose2(0.0, 0.052, 0.0)}
    goal = {0: Pose2(-0.2, -0.1, 0.0), 1: Pose2(0.25, 0.1, 0.0), 2: Pose2(0.0, 0.052, 0.0)}
    opts = TaskPlannerOptions(margin=cell.tabletop.clearance, grasp_room=room)
    plan = plan_next_step(objects, start, goal, ArmState(), ArmState(), opts)
    assert plan.graph is not None
    assert (0, 1) in plan.graph.grasp_edges() or (0, 2) in plan.graph.grasp_edges()
    assert plan.graph.edges() == []  # footprints alone see no dependency
    for c in plan.candidates:
        assert 0 not in c.object_ids
    res = plan_task_only(Instance("boxed", "M", objects, start, goal), cell.tabletop, options=opts)
    assert res.success, res.message


def test_object_at_goal_makes_room_and_stays_out(room, cell):
    # 1 and 2 stand at their goals around 0's goal: 0 can only be placed after one leaves.
    objects = {0: _box(0, 0.045), 1: _box(1), 2: _box(2)}
    goal = {0: Pose2(0.0, 0.0, 0.0), 1: Pose2(0.052, 0.0, 0.0), 2: Pose2(0.0, 0.052, 0.0)}
    start = {**goal, 0: Pose2(-0.25, -0.1, 0.0)}
    a = analyse(room, objects, start, goal, done=[1, 2])
    assert 0 in a.goal_boxed and a.make_room
    opts = TaskPlannerOptions(margin=cell.tabletop.clearance, grasp_room=room)
    res = plan_task_only(Instance("room", "M", objects, start, goal), cell.tabletop, options=opts)
    assert res.success, res.message
    order = [m.object_id for s in res.steps for m in s.moves]
    placed_0 = next(k for k, s in enumerate(res.steps) if any(m.object_id == 0 for m in s.moves))
    first_out = next(k for k, s in enumerate(res.steps) if any(m.to_buffer for m in s.moves))
    assert first_out <= placed_0
    assert len(order) == 3  # one make-room move, 0, the mover back


def test_mutually_boxed_in_goals_are_infeasible_up_front(room, cell):
    # A 2x2 block of tall boxes 6 mm apart: every grasp of each hits a neighbour.
    objects = {i: _box(i) for i in range(4)}
    goal = {i: Pose2(0.046 * (i % 2), 0.046 * (i // 2), 0.0) for i in range(4)}
    start = {i: Pose2(-0.25 + 0.12 * i, -0.15, 0.0) for i in range(4)}
    with pytest.raises(InfeasibleError, match=r"objects \[0, 1, 2, 3\] are boxed in at their goal"):
        check_grasp_room(room, objects, start, goal)
    opts = TaskPlannerOptions(margin=cell.tabletop.clearance, grasp_room=room)
    res = plan_task_only(Instance("block", "M", objects, start, goal), cell.tabletop, options=opts)
    assert res.status == "INFEASIBLE" and not res.steps


def test_progress_monitor_refuses_repeats():
    start = {0: Pose2(0.0, 0.0, 0.0), 1: Pose2(0.1, 0.0, 0.0)}
    monitor = ProgressMonitor(start)
    low = Measure(0, 1)
    buffered = {**start, 0: Pose2(0.2, 0.2, 0.0)}
    moves = [MoveRecord(0, buffered[0], True)]
    assert monitor.refusal(moves, buffered, lambda _: low) is None
    monitor.record(moves, buffered, lambda _: low)
    # Back to the start arrangement: refused.
    assert "already had" in monitor.refusal([MoveRecord(0, start[0], False)], start, lambda _: low)
    # Buffer to buffer without a higher measure: refused; with one: allowed.
    again = {**start, 0: Pose2(-0.2, 0.2, 0.0)}
    move = [MoveRecord(0, again[0], True)]
    assert "buffer to a buffer" in monitor.refusal(move, again, lambda _: low)
    assert monitor.refusal(move, again, lambda _: Measure(1, 0)) is None


def test_progress_monitor_refuses_leaving_a_goal_again_without_progress():
    # The livelock the arrangement rule cannot see: an object leaves its goal for a new
    # buffer pose each time, so no arrangement repeats.
    goal = {0: Pose2(0.0, 0.0, 0.0), 1: Pose2(0.1, 0.0, 0.0)}
    start = {0: goal[0], 1: Pose2(-0.1, 0.1, 0.0)}
    monitor = ProgressMonitor(start, goal)
    low = Measure(1, 0)
    out = {**start, 0: Pose2(0.2, 0.2, 0.0)}
    leave = [MoveRecord(0, out[0], True, goal[0])]
    assert monitor.refusal(leave, out, lambda _: low) is None
    monitor.record(leave, out, lambda _: low)
    back = [MoveRecord(0, goal[0], False, out[0])]
    monitor.record(back, start, lambda _: low)
    out2 = {**start, 0: Pose2(-0.2, 0.2, 0.0)}  # another buffer: no arrangement repeats
    again = [MoveRecord(0, out2[0], True, goal[0])]
    why = monitor.refusal(again, out2, lambda _: low)
    assert why is not None and "object 0 from its goal to a buffer again" in why
    # With the table closer to the goal in between, it may leave again.
    assert monitor.refusal(again, out2, lambda _: Measure(2, 0)) is None


def test_pick_and_place_need_one_grasp_free_at_both_ends(room, cell):
    # 0's neighbour where it lies (1, along x) leaves only the grasps closing along y;
    # at its goal a neighbour (2, along y) leaves only those closing along x. The fingers
    # keep their grasp from pick to place, so 0 cannot go straight to its goal.
    objects = {0: _box(0, 0.045), 1: _box(1), 2: _box(2)}
    start = {0: Pose2(0.0, 0.0, 0.0), 1: Pose2(0.052, 0.0, 0.0), 2: Pose2(-0.2, -0.048, 0.0)}
    goal = {0: Pose2(-0.2, -0.1, 0.0), 1: Pose2(0.052, 0.0, 0.0), 2: Pose2(-0.2, -0.048, 0.0)}
    a = analyse(room, objects, start, goal, done=[1, 2])
    assert a.can_pick(0)
    assert any(not b for b in a.goal_blockers[0])  # a goal grasp alone is free
    assert a.relay[0] == frozenset()  # but only objects at their goals are in the way
    assert not a.can_place(0)
    opts = TaskPlannerOptions(margin=cell.tabletop.clearance, grasp_room=room)
    plan = plan_next_step(objects, start, goal, ArmState(), ArmState(), opts)
    moves = [t for c in plan.candidates for t in (c.left, c.right) if t.object_id == 0]
    assert moves and all(t.to_buffer for t in moves)
    res = plan_task_only(Instance("relay", "M", objects, start, goal), cell.tabletop, options=opts)
    assert res.success, res.message
    assert [m.object_id for s in res.steps for m in s.moves] == [0, 0]  # buffer, then goal
    # When the neighbour in the way still has to move, 0 waits for it instead.
    goal_1_moves = {**goal, 1: Pose2(0.25, 0.15, 0.0)}
    a = analyse(room, objects, start, goal_1_moves, done=[2])
    assert a.relay[0] == frozenset({1}) and 1 in a.edges()[0]
    plan = plan_next_step(objects, start, goal_1_moves, ArmState(), ArmState(), opts)
    assert (0, 1) in plan.graph.grasp_edges()
    res = plan_task_only(
        Instance("wait", "M", objects, start, goal_1_moves), cell.tabletop, options=opts
    )
    assert res.success, res.message
    assert res.actions == 2  # 1 leaves, then 0 goes straight to its goal


def test_progress_monitor_remembers_the_table_as_seen_not_as_planned():
    # EXECUTE: object 0 was placed at its goal but is seen turned beyond the tolerance.
    # Placing it at its goal again is not a repeat: the planned arrangement never was.
    start = {0: Pose2(0.2, 0.2, 0.0), 1: Pose2(0.1, 0.0, 0.0)}
    goal = {0: Pose2(0.0, 0.0, 0.0), 1: start[1]}
    monitor = ProgressMonitor(start, goal)
    low = Measure(1, 0)
    seen = {**goal, 0: Pose2(0.0, 0.0, 0.2)}
    monitor.record([MoveRecord(0, goal[0], False, start[0])], seen, lambda _: low)
    again = [MoveRecord(0, goal[0], False, seen[0])]
    assert monitor.refusal(again, goal, lambda _: low) is None
    # The arrangement seen is remembered, and so is the start.
    assert "already had" in monitor.refusal([MoveRecord(0, seen[0], False)], seen, lambda _: low)
    assert "already had" in monitor.refusal([MoveRecord(0, start[0], False)], start, lambda _: low)
