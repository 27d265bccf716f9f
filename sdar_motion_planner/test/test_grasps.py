"""Grasps on the real 2F-85: the pinch point at the grasp height, pads clear before closing."""

import numpy as np
import pytest
from sdar_description.gripper import knuckle_at, pinch_point
from sdar_motion_planner.collision import CollisionScene, object_transform
from sdar_motion_planner.grasps import (
    blocked_directions,
    direction_bit,
    finger_extent,
    fingers_clear,
    grasp_height,
    sample_grasps,
)
from sdar_motion_planner.sdar_m import MotionOptions
from sdar_task_planner.arrangement import ObjectSpec, Pose2, Shape

OBJECTS = [
    ObjectSpec(0, Shape.BOX, (0.04, 0.05, 0.06)),
    ObjectSpec(1, Shape.CYLINDER, (0.03, 0.03, 0.03)),
    ObjectSpec(2, Shape.BOX, (0.065, 0.02, 0.1)),
]


@pytest.mark.parametrize("spec", OBJECTS, ids=lambda s: f"{s.shape.value}{s.size}")
def test_the_pinch_point_lies_on_the_grasp_point(cell, spec):
    """With the fingers closed on the object's width, the pad centres' midpoint is where
    the grasp puts it: on the object's axis, at the grasp height."""
    g = cell.gripper
    pose = Pose2(0.05, -0.1, 0.4)
    for grasp in sample_grasps(cell, spec, approach_angles=(0.0, 0.3)):
        tcp = grasp.tcp_at(spec, pose)
        pinch_tool0 = pinch_point(g.raw, knuckle_at(g.raw, grasp.width))
        # tool0 = tcp · Tz(-tcp_offset); the pinch point in the table frame:
        pinch = tcp[:3, :3] @ (pinch_tool0 - g.tcp_offset) + tcp[:3, 3]
        centre = object_transform(spec, pose)[:3, 3]
        np.testing.assert_allclose(pinch[:2], centre[:2], atol=1e-3)
        assert abs(pinch[2] - grasp_height(cell, spec, grasp.width)) < 1e-3


def test_finger_clearance_keeps_the_modelled_pads_off_the_object(cell):
    """finger_clearance is derived from the gripper model: at the pre-grasp opening the
    modelled pad (which encloses the real one with margin) keeps the planner's margin
    plus 1 mm from the object's faces."""
    margin = MotionOptions().collision_margin
    for width in (0.015, 0.03, 0.05, 0.065):
        opening = width + 2 * cell.gripper.finger_clearance
        inner = finger_extent(cell, opening).inner
        assert inner - 0.5 * width >= margin + 0.001, (width, inner)


def test_an_open_gripper_around_an_object_is_free_and_closing_it_grasps(cell):
    spec = OBJECTS[0]
    pose = Pose2(0.0, 0.1, 0.0)
    scene = CollisionScene(cell, {0: spec}, margin=MotionOptions().collision_margin)
    scene.set_object_poses({0: pose})
    from sdar_motion_planner.arm_ik import arm_ik

    for grasp in sample_grasps(cell, spec, approach_angles=(0.0,))[:2]:
        q, ok = arm_ik(cell, "left", grasp.tcp_at(spec, pose)[None], seed=cell.home)
        assert ok[0].any()
        k = int(np.argmin(np.where(ok[0], np.abs(q[0] - cell.home).sum(axis=1), np.inf)))
        full = np.concatenate([q[0, k], cell.home])
        scene.set_fingers("left", grasp.opening)
        assert not scene.in_collision(full), scene.colliding_pairs(full)
        # The same fingers closed on the object without holding it: they cut into it.
        scene.set_fingers("left", grasp.width)
        assert scene.in_collision(full)
        scene.attach("left", 0, np.linalg.inv(grasp.object_T_tcp))
        assert not scene.in_collision(full)
        scene.detach("left")
        scene.set_object_poses({0: pose})


def test_finger_tips_keep_off_the_table_on_the_lowest_objects(cell):
    low = ObjectSpec(0, Shape.BOX, (0.03, 0.03, cell.tabletop.min_height))
    for width in (0.015, 0.03):
        below = finger_extent(cell, width).below
        assert grasp_height(cell, low, width) - below >= 0.004


def test_a_grasp_sets_blocked_directions_are_the_grasps_fingers_clear_refuses(cell):
    """SDAR-M asks once per neighbour for a whole grasp set: the same answer per grasp."""
    rng = np.random.default_rng(4)
    objects = {k: ObjectSpec(k, OBJECTS[k % 3].shape, OBJECTS[k % 3].size) for k in range(12)}
    refused = total = 0
    for trial in range(20):
        poses = {
            k: Pose2(*rng.uniform(-0.12, 0.12, 2), float(rng.uniform(-np.pi, np.pi)))
            for k in objects
        }
        oid = trial % len(objects)
        spec, pose = objects[oid], poses.pop(oid)
        grasps = sample_grasps(cell, spec)
        mask = blocked_directions(cell, spec, pose, objects=objects, neighbours=poses)
        for g in grasps:
            clear = fingers_clear(cell, g, spec, pose, objects=objects, neighbours=poses)
            assert clear == (not mask & direction_bit(cell, spec, g))
            refused += not clear
            total += 1
        # Asked about some directions only, it stops once they are all blocked: those
        # bits are still exact.
        wanted = direction_bit(cell, spec, grasps[0])
        part = blocked_directions(
            cell, spec, pose, objects=objects, neighbours=poses, wanted=wanted
        )
        assert part & wanted == mask & wanted
    assert 0 < refused < total  # cluttered enough to block some grasps, not all
