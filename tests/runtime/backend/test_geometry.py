"""The back end's geometry on exact, analytic cases: projection, triangulation, PnP, parallax."""

import cv2
import numpy as np
import pytest

from mvoformer.runtime import geometry as G
from mvoformer.runtime.backend import geometry as V

K = np.array([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])


def pose(rotvec, t) -> np.ndarray:
    return G.se3(G.rotvec_to_matrix(np.asarray(rotvec, float)[None]), np.asarray(t, float)[None])[0]


def scene(n: int = 200, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.c_[rng.uniform(-4, 4, n), rng.uniform(-3, 3, n), rng.uniform(4, 20, n)]  # (N, 3) world


def pixels(p: np.ndarray, points: np.ndarray) -> np.ndarray:
    cw = V.world_to_camera(p)
    return V.project(points @ cw[:3, :3].T + cw[:3, 3], K)


def test_world_to_camera_inverts_the_pose():
    p = pose([0.1, -0.2, 0.3], [1.0, 2.0, -0.5])
    np.testing.assert_allclose(V.world_to_camera(p) @ p, np.eye(4), atol=1e-12)


def test_triangulation_recovers_exact_points_and_their_ray_angles():
    points = scene()
    a, b = np.eye(4), pose([0.0, 0.05, 0.0], [0.5, 0.0, 0.2])
    found, angle = V.triangulate(a, b, pixels(a, points), pixels(b, points), K)
    np.testing.assert_allclose(found, points, atol=1e-6)
    ra, rb = points - a[:3, 3], points - b[:3, 3]
    expected = np.degrees(np.arccos(np.sum(ra * rb, 1) / np.linalg.norm(ra, axis=1) / np.linalg.norm(rb, axis=1)))
    np.testing.assert_allclose(angle, expected, atol=1e-6)
    assert np.all(V.depths(b, found) > 0)
    np.testing.assert_allclose(V.reprojection_px(b, found, pixels(b, points), K), 0.0, atol=1e-6)


def test_pnp_recovers_the_pose_from_a_poor_guess_and_flags_outliers():
    points = scene(150)
    truth = pose([0.02, -0.1, 0.01], [0.3, -0.1, 1.0])
    xy = pixels(truth, points)
    xy[:10] += 25.0  # ten gross outliers
    guess = pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])  # 6 deg and 1 m off: PnP RANSAC first
    found, outliers = V.solve_pnp(points, xy, K, guess, limit_px=3.0, min_points=15)
    np.testing.assert_allclose(found, truth, atol=1e-6)
    assert outliers[:10].all() and not outliers[10:].any()


def test_pnp_gives_up_with_too_few_points():
    points = scene(10)
    truth = pose([0.0, 0.0, 0.0], [0.1, 0.0, 0.5])
    found, outliers = V.solve_pnp(points, pixels(truth, points), K, truth, 3.0, min_points=15)
    assert found is None and not outliers.any()


@pytest.mark.parametrize("rotvec", [[0.0, 0.05, 0.0], [0.03, -0.02, 0.04]])
def test_parallax_of_a_pure_rotation_is_zero_and_of_a_translation_is_not(rotvec):
    points = scene()
    a = np.eye(4)
    rotated = pose(rotvec, [0.0, 0.0, 0.0])
    assert np.max(V.parallax_px(pixels(a, points), pixels(rotated, points), K)) < 1e-6
    moved = pose(rotvec, [0.6, 0.0, 0.0])
    assert np.percentile(V.parallax_px(pixels(a, points), pixels(moved, points), K), 75) > 5.0


def test_relative_pose_is_the_essential_matrix_solution_with_a_unit_baseline():
    points = scene(300)
    a, b = np.eye(4), pose([0.01, 0.04, -0.01], [0.4, 0.05, 0.3])
    xa, xb = pixels(a, points), pixels(b, points)
    xb[:20] += np.random.default_rng(3).uniform(-30, 30, (20, 2))  # epipolar outliers
    rel, inliers = V.relative_pose(xa, xb, K, threshold_px=1.0)
    # MSAC's least-squares polish stops within ~0.005 deg (rotation) and 0.03 deg (direction) of the exact
    # solution on exact data: what the back end's bundle adjustment then refines
    np.testing.assert_allclose(rel[:3, :3], b[:3, :3], atol=2e-4)
    np.testing.assert_allclose(rel[:3, 3], b[:3, 3] / np.linalg.norm(b[:3, 3]), atol=1e-3)
    assert inliers[:20].sum() <= 2 and inliers[20:].mean() > 0.99  # a random shift can land on its epipolar line


def test_pnp_from_a_poor_guess_refines_on_ransac_s_inliers_only():
    """Two fifths of the tracks gross outliers and a guess 6 deg off: RANSAC finds the inliers, and the first
    least-squares solve starts from them alone (from every point, the outliers pull it where fewer than
    ``min_points`` reproject within the limit, and the pose is lost although RANSAC had it)."""
    points = scene(40)
    truth = pose([0.02, -0.1, 0.01], [0.3, -0.1, 1.0])
    xy = pixels(truth, points)
    rng = np.random.default_rng(100)
    angle = rng.uniform(0, 2 * np.pi, 16)
    xy[:16] += rng.uniform(20, 80, 16)[:, None] * np.c_[np.cos(angle), np.sin(angle)]  # 16 of 40, 20-80 px off
    cv2.setRNGSeed(0)  # RANSAC's draws
    found, outliers = V.solve_pnp(points, xy, K, pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]), limit_px=3.0, min_points=15)
    assert found is not None
    np.testing.assert_allclose(found, truth, atol=1e-6)
    assert outliers[:16].all() and not outliers[16:].any()
