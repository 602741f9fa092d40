"""Geometry against scipy (the official code's library) and analytic cases."""

import numpy as np
import pytest

from mvoformer.runtime import geometry as G

Rotation = pytest.importorskip("scipy.spatial.transform").Rotation


@pytest.fixture
def rotvecs():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(200, 3))
    v *= (rng.uniform(0, np.pi, size=200) / np.linalg.norm(v, axis=1))[:, None]
    v[:3] = [[0, 0, 0], [1e-10, 0, 0], [0, 0, np.pi - 1e-9]]  # zero, tiny, near pi
    return v


def test_rotvec_matrix_quat_match_scipy(rotvecs):
    ref = Rotation.from_rotvec(rotvecs)
    m = G.rotvec_to_matrix(rotvecs)
    np.testing.assert_allclose(m, ref.as_matrix(), atol=1e-12)
    q = G.matrix_to_quat(m)
    q_ref = ref.as_quat()
    q_ref = np.where(q_ref[:, 3:4] < 0, -q_ref, q_ref)
    np.testing.assert_allclose(q, q_ref, atol=1e-9)
    np.testing.assert_allclose(G.quat_to_matrix(q), m, atol=1e-12)
    np.testing.assert_allclose(G.matrix_to_rotvec(m)[3:], rotvecs[3:], atol=1e-9)


def test_compose_matches_official_recipe():
    """P_0 = I and P_{i+1} = P_i M_i, as motion_ses2pose_quats (scipy rotvec, right-multiplication)."""
    rng = np.random.default_rng(1)
    motions = np.concatenate([rng.normal(size=(20, 3)), rng.normal(scale=0.1, size=(20, 3))], axis=1)
    poses = G.compose_motions(motions)
    assert poses.shape == (21, 4, 4)
    np.testing.assert_array_equal(poses[0], np.eye(4))
    p = np.eye(4)
    for mo in motions:
        m = np.eye(4)
        m[:3, :3] = Rotation.from_rotvec(mo[3:]).as_matrix()
        m[:3, 3] = mo[:3]
        p = p @ m
    np.testing.assert_allclose(poses[-1], p, atol=1e-12)
    np.testing.assert_allclose(G.matrices_to_motions(G.relative_motions(poses)), motions, atol=1e-9)
    np.testing.assert_allclose(G.tum_to_poses(G.poses_to_tum(poses)), poses, atol=1e-12)


def test_ned_camera_round_trip_and_axes():
    """Moving forward in NED (+x) is +z in the camera convention; a yaw to the right (about NED +z,
    down) is a rotation about camera +y (down)."""
    fwd = G.se3(np.eye(3)[None], np.array([[1.0, 0, 0]]))
    np.testing.assert_allclose(G.ned_to_camera(fwd)[0, :3, 3], [0, 0, 1])
    yaw = G.se3(G.rotvec_to_matrix(np.array([[0, 0, 0.3]])), np.zeros((1, 3)))
    np.testing.assert_allclose(G.matrix_to_rotvec(G.ned_to_camera(yaw)[:, :3, :3]), [[0, 0.3, 0]], atol=1e-12)
    rng = np.random.default_rng(2)
    poses = G.compose_motions(rng.normal(scale=0.2, size=(5, 6)))
    np.testing.assert_allclose(G.camera_to_ned(G.ned_to_camera(poses)), poses, atol=1e-12)
