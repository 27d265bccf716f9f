"""The numpy prefilter of CollisionScene.in_collision_batch against every pair in turn."""

import numpy as np
import pytest
from sdar_motion_planner.collision import CollisionScene
from sdar_task_planner.arrangement import ObjectSpec, Pose2, Shape

from sdar_motion_planner import collision


def _objects(n):
    return {
        i: ObjectSpec(i, Shape.BOX if i % 2 else Shape.CYLINDER, (0.05, 0.04, 0.07))
        for i in range(n)
    }


def _layout(i, theta):
    return Pose2(-0.25 + 0.1 * (i % 6), -0.12 + 0.24 * (i // 6), theta)


def _exhaustive(scene, qs):
    return np.array([scene.in_collision_exhaustive(q) for q in qs])


def _near_contact(scene, rng, cell, n, steps=14):
    """States a fraction of a millimetre from contact: bisect between free and colliding."""
    home = np.concatenate([cell.home, cell.home])
    out = []
    while len(out) < n:
        a, b = home + rng.normal(0, 0.2, 12), home + rng.normal(0, 0.8, 12)
        if scene.in_collision_exhaustive(a) or not scene.in_collision_exhaustive(b):
            continue
        for _ in range(steps):
            mid = 0.5 * (a + b)
            if scene.in_collision_exhaustive(mid):
                b = mid
            else:
                a = mid
        out += [a, b]
    return np.array(out)


@pytest.fixture(autouse=True)
def _always_prefilter(monkeypatch):
    """Small batches too go through the prefilter in these tests."""
    monkeypatch.setattr(collision, "_PREFILTER_MIN_BATCH", 0)
    monkeypatch.setattr(collision, "_PREFILTER_CHUNK", 97)  # several uneven passes


@pytest.mark.parametrize("margin", [0.0, 0.004])
def test_prefilter_matches_exhaustive_across_the_workspace(cell, margin):
    rng = np.random.default_rng(11)
    scene = CollisionScene(cell, _objects(12), margin=margin)
    scene.set_object_poses({i: _layout(i, 0.3 * i) for i in range(12)})
    lo, hi = cell.planning_bounds()
    home = np.concatenate([cell.home, cell.home])
    qs = np.concatenate([home + rng.normal(0, 0.4, (500, 12)), rng.uniform(lo, hi, (300, 12))])
    ref = _exhaustive(scene, qs)
    np.testing.assert_array_equal(scene.in_collision_batch(qs), ref)
    assert 0.05 < ref.mean() < 0.95


@pytest.mark.parametrize("margin", [0.0, 0.01])
def test_prefilter_decides_nothing_near_contact_that_coal_would_not(cell, margin):
    """A pair's verdict within the band of its margin is left to Coal.

    Coal itself is not repeatable there (GJK warm-starts from the previous query), so the
    states compared are those the prefilter decided on its own.
    """
    rng = np.random.default_rng(3)
    scene = CollisionScene(cell, _objects(8), margin=margin)
    scene.set_object_poses({i: _layout(i, 0.5 * i) for i in range(8)})
    held = np.eye(4)
    held[2, 3] = 0.06
    scene.set_fingers("left", 0.05)
    scene.attach("left", 0, held)
    qs = np.concatenate([_near_contact(scene, rng, cell, 40, steps) for steps in (8, 12, 30)])
    scene.in_collision_batch(qs[:1])  # builds the prefilter
    full = np.repeat(scene.q_full[None], len(qs), axis=0)
    full[:, scene._arm_q_index] = qs
    hit, states, _ = scene._prefilter.classify(full)
    decided = hit | ~np.isin(np.arange(len(qs)), states)
    assert decided.sum() >= 5
    np.testing.assert_array_equal(hit[decided], _exhaustive(scene, qs[decided]))


def test_prefilter_follows_scene_changes(cell):
    rng = np.random.default_rng(5)
    scene = CollisionScene(cell, _objects(6), margin=0.003)
    home = np.concatenate([cell.home, cell.home])
    qs = home + rng.normal(0, 0.5, (300, 12))
    held = np.eye(4)
    held[2, 3] = 0.05
    steps = [
        lambda: scene.set_object_poses({i: _layout(i, 0.2 * i) for i in range(6)}),
        lambda: scene.set_fingers("right", 0.02),
        lambda: scene.attach("right", 2, held),
        lambda: scene.attach("left", 3, held),
        lambda: scene.set_object_poses({i: _layout(i, 1.0) for i in (0, 1, 4)}),
        lambda: scene.detach("right"),
        lambda: scene.set_object_poses({i: _layout(i, 0.0) for i in range(6) if i != 3}),
    ]
    for step in steps:
        step()
        np.testing.assert_array_equal(scene.in_collision_batch(qs), _exhaustive(scene, qs))


def test_static_collision_makes_every_state_collide(cell):
    """Two objects placed into each other (pairs between them are off unless one is held)
    and an object inside a robot base (always on) — the latter collides everywhere."""
    scene = CollisionScene(cell, _objects(2))
    base = cell.home  # any
    scene.set_object_poses({0: Pose2(0.0, 0.0, 0.0), 1: Pose2(0.01, 0.0, 0.0)})
    qs = np.concatenate([base, base])[None] + np.zeros((5, 12))
    np.testing.assert_array_equal(scene.in_collision_batch(qs), _exhaustive(scene, qs))
    model = scene.model
    left_base = model.jointPlacements[model.getJointId("left_shoulder_pan_joint")].translation
    scene.set_object_poses({0: Pose2(float(left_base[0]), float(left_base[1]), 0.0)})
    ref = _exhaustive(scene, qs)
    assert ref.all()
    np.testing.assert_array_equal(scene.in_collision_batch(qs), ref)


def test_empty_and_single_batches(cell):
    scene = CollisionScene(cell, _objects(2))
    assert scene.in_collision_batch(np.zeros((0, 12))).shape == (0,)
    q = np.concatenate([cell.home, cell.home])
    assert scene.in_collision_batch(q).tolist() == [scene.in_collision_exhaustive(q)]
