import math

import numpy as np
import pytest
from sdar_task_planner.arrangement import ObjectSpec, Pose2, Shape
from sdar_task_planner.geometry import footprint_distance, footprints_conflict, outside_distance


def _samples(spec: ObjectSpec, pose: Pose2, n: int = 60) -> np.ndarray:
    """Points filling a footprint (the brute-force reference)."""
    if spec.shape is Shape.CYLINDER:
        r = 0.5 * spec.size[0]
        rho = r * np.sqrt(np.linspace(0, 1, n))[:, None]
        phi = np.linspace(0, 2 * np.pi, n, endpoint=False)[None, :]
        local = np.stack([(rho * np.cos(phi)).ravel(), (rho * np.sin(phi)).ravel()], axis=1)
    else:
        u = np.linspace(-0.5, 0.5, n)
        gx, gy = np.meshgrid(u * spec.size[0], u * spec.size[1])
        local = np.stack([gx.ravel(), gy.ravel()], axis=1)
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    return local @ np.array([[c, s], [-s, c]]) + np.array([pose.x, pose.y])


def _brute_distance(a, pa, b, pb) -> float:
    pts_a, pts_b = _samples(a, pa), _samples(b, pb)
    d = np.linalg.norm(pts_a[:, None, :] - pts_b[None, ::7, :], axis=-1)
    return float(d.min())


@pytest.mark.parametrize("seed", range(60))
def test_distance_matches_sampled_reference(seed):
    rng = np.random.default_rng(seed)
    shapes = [Shape.BOX, Shape.CYLINDER]
    specs = []
    for k in range(2):
        shape = shapes[rng.integers(2)]
        if shape is Shape.BOX:
            size = (rng.uniform(0.02, 0.06), rng.uniform(0.02, 0.06), 0.05)
        else:
            d = rng.uniform(0.02, 0.06)
            size = (d, d, 0.05)
        specs.append(ObjectSpec(k, shape, size))
    pa = Pose2(0.0, 0.0, rng.uniform(-np.pi, np.pi))
    pb = Pose2(*rng.uniform(-0.07, 0.07, 2), rng.uniform(-np.pi, np.pi))
    exact = footprint_distance(specs[0], pa, specs[1], pb)
    reference = _brute_distance(specs[0], pa, specs[1], pb)
    # Sampling overestimates the true distance by at most the grid spacing.
    assert exact <= reference + 1e-9
    assert reference - exact < 0.004
    assert footprints_conflict(specs[0], pa, specs[1], pb, margin=0.01) == (exact < 0.01)


def test_touching_boxes_do_not_conflict_without_margin():
    a = ObjectSpec(0, Shape.BOX, (0.04, 0.04, 0.05))
    assert not footprints_conflict(a, Pose2(0, 0, 0), a, Pose2(0.04, 0, 0))
    assert footprints_conflict(a, Pose2(0, 0, 0), a, Pose2(0.0399, 0, 0))
    assert footprints_conflict(a, Pose2(0, 0, 0), a, Pose2(0.043, 0, 0), margin=0.004)


def test_rotated_box_corner_overlap():
    a = ObjectSpec(0, Shape.BOX, (0.04, 0.04, 0.05))
    # A 45° box reaches 0.02*sqrt(2) = 0.0283 from its centre along x.
    assert footprints_conflict(a, Pose2(0, 0, math.pi / 4), a, Pose2(0.047, 0, 0))
    assert not footprints_conflict(a, Pose2(0, 0, math.pi / 4), a, Pose2(0.049, 0, 0))


def test_outside_distance_of_rotated_box():
    a = ObjectSpec(0, Shape.BOX, (0.04, 0.02, 0.05))
    assert outside_distance(a, Pose2(0.0, 0.0, 0.0), (-0.1, 0.1), (-0.1, 0.1)) == 0.0
    assert outside_distance(a, Pose2(0.09, 0.0, 0.0), (-0.1, 0.1), (-0.1, 0.1)) == pytest.approx(
        0.01
    )
    assert outside_distance(
        a, Pose2(0.0, 0.095, math.pi / 2), (-0.1, 0.1), (-0.1, 0.1)
    ) == pytest.approx(0.015)
