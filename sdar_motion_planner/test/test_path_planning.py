"""OMPL paths in the 12-DoF space: what the planner lets through is free at the checker's step."""

import numpy as np
import pytest
from sdar_motion_planner.collision import CollisionScene
from sdar_motion_planner.path_planning import PathOptions, densify, plan_arm_path, plan_path
from sdar_task_planner.arrangement import ObjectSpec, Pose2, Shape


def _scene(cell):
    objects = {i: ObjectSpec(i, Shape.BOX, (0.05, 0.05, 0.12)) for i in range(8)}
    scene = CollisionScene(cell, objects, margin=0.004)
    scene.set_object_poses({i: Pose2(-0.3 + 0.085 * i, 0.02 * (i % 3), 0.2 * i) for i in objects})
    return scene


def test_an_ompl_path_around_the_objects_is_free_at_the_checkers_resolution(cell):
    scene = _scene(cell)
    lo, hi = cell.planning_bounds()
    home = np.concatenate([cell.home, cell.home])
    rng = np.random.default_rng(2)
    ends = home + rng.normal(0, 0.5, (4000, 12))
    ends = ends[~scene.in_collision_batch(ends)]
    planned = 0
    for a, b in zip(ends[0::2], ends[1::2], strict=False):
        if not scene.in_collision_batch(densify(np.stack([a, b]))).any():
            continue  # the straight segment: OMPL is not asked
        path = plan_path(scene, a, b, lower=lo, upper=hi, options=PathOptions())
        if path is None:
            continue
        planned += 1
        np.testing.assert_allclose(path[0], a)
        np.testing.assert_allclose(path[-1], b)
        assert len(path) > 2
        assert not any(scene.in_collision_exhaustive(q) for q in densify(path, 0.02))
        if planned == 3:
            break
    assert planned == 3


def test_an_ompl_query_stops_after_its_budget_of_checks(cell, monkeypatch):
    """The search's budget is a count of state checks, not a time (a plan must not depend
    on the machine's speed): a query with no answer stops after about that many checks,
    whatever the wall-time guard allows."""
    scene = _scene(cell)
    lo, hi = cell.planning_bounds()
    a = np.concatenate([cell.home, cell.home])
    b = a.copy()
    b[0] += 1.0  # the left shoulder pan turned by 1 rad
    assert not scene.in_collision_batch(densify(np.stack([a, b]))).any()
    # A wall across the whole joint space halfway between them: no path exists.
    wall = (a[0] + b[0]) / 2
    batch, single, calls = scene.in_collision_batch, scene.in_collision, [0]

    def walled(q):
        calls[0] += 1
        return abs(q[0] - wall) < 0.1 or single(q)

    monkeypatch.setattr(scene, "in_collision", walled)
    monkeypatch.setattr(
        scene, "in_collision_batch", lambda qs: (np.abs(qs[:, 0] - wall) < 0.1) | batch(qs)
    )
    counts = {}
    for checks in (40, 4000):
        calls[0] = 0
        options = PathOptions(checks=checks, timeout=600.0, simplify=False)
        assert plan_path(scene, a, b, lower=lo, upper=hi, options=options) is None
        counts[checks] = calls[0]
    # Each search stops at the first iteration past its budget (an iteration checks one
    # extension of each tree, a few hundred states at most).
    assert 40 <= counts[40] < 1000
    assert 4000 <= counts[4000] < 5000
    with pytest.raises(ValueError, match="checks must be >= 1"):
        PathOptions(checks=0)


def test_densify_keeps_every_sample_and_adds_states_at_most_resolution_apart():
    rng = np.random.default_rng(3)
    q = np.cumsum(rng.normal(0.0, 0.03, (200, 12)), axis=0)
    q[50] = q[49]  # a repeated sample (an arm at rest)
    out = densify(q, 0.02)
    steps = np.maximum(1, np.ceil(np.abs(np.diff(q, axis=0)).max(axis=1) / 0.02)).astype(int)
    ends = np.concatenate([[0], np.cumsum(steps)])
    assert len(out) == ends[-1] + 1
    assert np.array_equal(out[ends], q)  # every sample exactly, in order
    assert np.abs(np.diff(out, axis=0)).max() <= 0.02 + 1e-12
    # Between two samples the added states lie on the straight segment, evenly spaced.
    k = int(np.argmax(steps))
    piece = out[ends[k] : ends[k + 1] + 1]
    expected = q[k] + np.linspace(0.0, 1.0, steps[k] + 1)[:, None] * (q[k + 1] - q[k])
    assert np.allclose(piece, expected, atol=1e-12)


def test_one_arm_goes_around_every_configuration_given_for_the_other(cell):
    """plan_arm_path: the left arm from a to b, clear of the right arm at each of its
    given configurations (the asynchronous scheduler's detours); None when the other
    arm stands where the left must end."""
    scene = _scene(cell)
    lo, hi = cell.limits.position_min, cell.limits.position_max
    rng = np.random.default_rng(5)
    home = np.concatenate([cell.home, cell.home])
    found = 0
    for _ in range(400):
        q = home + rng.normal(0, 0.6, (3, 12))
        a, b, right = q[0, :6], q[1, :6], [q[2, 6:], home[6:]]
        states = [np.concatenate([x, y]) for x in (a, b) for y in right]
        if scene.in_collision_batch(np.array(states)).any():
            continue
        blocked = np.array([np.concatenate([x, right[0]]) for x in densify(np.stack([a, b]))])
        if not scene.in_collision_batch(blocked).any():
            continue  # the straight segment is clear: nothing to go around
        path = plan_arm_path(scene, 0, a, b, right, lower=lo, upper=hi)
        if path is None:
            continue
        found += 1
        np.testing.assert_allclose(path[0], a)
        np.testing.assert_allclose(path[-1], b)
        for y in right:
            dense = densify(path, 0.02)
            assert not any(scene.in_collision_exhaustive(np.concatenate([x, y])) for x in dense)
        # The right arm standing on the left's goal: no path.
        goal_blocker = next(
            y for y in home[6:] + rng.normal(0, 0.6, (2000, 6))
            if scene.in_collision(np.concatenate([b, y]))
            and not scene.in_collision(np.concatenate([a, y]))
        )  # fmt: skip
        assert plan_arm_path(scene, 0, a, b, [goal_blocker], lower=lo, upper=hi) is None
        if found == 2:
            break
    assert found == 2
