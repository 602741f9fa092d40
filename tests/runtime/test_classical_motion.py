"""The classical motion source (runtime/motion/classical.py, two_view.py): analytic two-view cases on a
rendered corridor, conventions, degenerate pairs, the flows it hands on."""

from __future__ import annotations

import numpy as np
import pytest

from mvoformer.runtime import geometry as G
from mvoformer.runtime.motion.classical import ClassicalMotion
from mvoformer.runtime.motion.two_view import (ClassicalConfig, Degenerate, correspondences, estimate_pair,
                                               relative_motion_ned)
from mvoformer.runtime.odometry import Odometry
from mvoformer.runtime.stage import FrameRecord, PassThrough

from tests.support.corridor import (INPUT, K_RENDER, SIZE, angle_deg, corridor_textures, pose_of, render,
                                    rotation_error_deg)


@pytest.fixture(scope="module")
def textures() -> list[np.ndarray]:
    return corridor_textures()


def two_view(textures, pose_2: np.ndarray, method: str = "msac"):
    """The classical source on two frames of the corridor: (source, first pose, second pose)."""
    source = ClassicalMotion(INPUT, config=ClassicalConfig(method=method))
    vo = Odometry(intrinsics=K_RENDER, motion=source, backend="none")
    (first,) = vo.track(render(textures, np.eye(4)), 0.0)
    (second,) = vo.track(render(textures, pose_2), 0.1)
    return source, first, second


def test_relative_motion_direction_and_ned_convention():
    """recoverPose's (R, t) maps camera-1 coordinates to camera 2's: camera 2 sits at -R^T t in camera 1."""
    pose_2 = pose_of([0.02, -0.05, 0.01], [0.1, -0.2, 1.0])
    r, t = pose_2[:3, :3].T, -pose_2[:3, :3].T @ pose_2[:3, 3]  # x_2 = R x_1 + t
    motion = relative_motion_ned(r, t)
    np.testing.assert_allclose(motion[:3], G.NED_FROM_CAM @ pose_2[:3, 3], atol=1e-12)
    np.testing.assert_allclose(motion[3:], G.NED_FROM_CAM @ [0.02, -0.05, 0.01], atol=1e-12)
    assert motion[0] == pytest.approx(1.0)  # forward (camera +z) is NED +x


# Measured at OpenCV 5.1: msac 0.02 deg / 0.36 deg, ransac (unrefined minimal sample) 0.07 deg / 2.2 deg.
@pytest.mark.parametrize("method,max_direction_deg", [("msac", 3.0), ("ransac", 5.0)])
def test_general_motion_recovers_rotation_and_translation_direction(textures, method, max_direction_deg):
    rotvec, centre = np.array([0.01, 0.03, -0.005]), np.array([0.05, -0.02, 0.25])
    source, first, second = two_view(textures, pose_of(rotvec, centre), method)
    est = source.last
    assert est.degenerate is None and est.inliers > 1000, source.stats.summary()
    np.testing.assert_allclose(first.matrix, np.eye(4), atol=1e-12)
    assert rotation_error_deg(second.matrix[:3, :3], G.rotvec_to_matrix(rotvec[None])[0]) < 0.5
    assert angle_deg(second.matrix[:3, 3], centre) < max_direction_deg
    assert np.linalg.norm(second.matrix[:3, 3]) == pytest.approx(1.0)  # network scale: recoverPose's unit step
    # the raw motion is in NED: forward motion is +x, and it matches the camera pose through PoseChain
    assert second.motion[0] > 0.9
    assert angle_deg(second.motion[:3], G.NED_FROM_CAM @ centre) < max_direction_deg
    np.testing.assert_allclose(second.motion[3:], G.NED_FROM_CAM @ rotvec, atol=np.radians(0.5))  # rotvec in NED


def test_static_pair_is_degenerate_with_no_motion(textures):
    source, _, second = two_view(textures, np.eye(4))
    assert source.last.degenerate is Degenerate.NO_PARALLAX
    assert source.last.parallax_px < 0.1
    np.testing.assert_array_equal(second.motion[:3], 0.0)
    assert np.degrees(np.linalg.norm(second.motion[3:])) < 0.05
    np.testing.assert_allclose(second.matrix, np.eye(4), atol=1e-3)
    assert source.stats.summary()["degenerate_by_reason"] == {"no_parallax": 1}


def test_pure_rotation_keeps_the_rotation_only_estimate(textures):
    rotvec = np.array([0.0, 0.04, 0.01])  # 2.4 deg yaw, a little roll, no translation
    source, _, second = two_view(textures, pose_of(rotvec, [0, 0, 0]))
    assert source.last.degenerate is Degenerate.NO_PARALLAX
    np.testing.assert_array_equal(second.matrix[:3, 3], 0.0)
    assert rotation_error_deg(second.matrix[:3, :3], G.rotvec_to_matrix(rotvec[None])[0]) < 0.5


def test_few_points_never_crash():
    k = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    p = np.random.default_rng(0).uniform(0, 300, (10, 2))
    est = estimate_pair(p, p + 5.0, k)
    assert est.degenerate is Degenerate.FEW_POINTS and np.all(np.isfinite(est.motion))
    est = estimate_pair(np.zeros((0, 2)), np.zeros((0, 2)), k)
    np.testing.assert_array_equal(est.motion, 0.0)


@pytest.mark.parametrize("kind", ["black", "noise"])
def test_textureless_and_random_frames_never_crash(kind):
    rng = np.random.default_rng(1)
    frames = [np.zeros(SIZE, np.uint8)] * 2 if kind == "black" else \
        [rng.integers(0, 256, SIZE, dtype=np.uint8) for _ in range(2)]  # no consistent flow between them
    source = ClassicalMotion(INPUT)
    vo = Odometry(intrinsics=K_RENDER, motion=source, backend="none")
    poses = [pose for f in frames for pose in vo.track(f)]
    assert source.last.degenerate is not None and np.all(np.isfinite(poses[1].matrix))
    np.testing.assert_array_equal(poses[1].motion[:3], 0.0)


def test_forward_backward_check_drops_inconsistent_flow():
    h, w = 64, 80
    fw = np.zeros((h, w, 2), np.float32)
    fw[...] = (2.0, 1.0)
    bw = -fw.copy()
    bw[:, 40:] = (3.0, 0.0)  # landing points in the right half come back elsewhere
    p1, p2 = correspondences(fw, bw, 4, 1.0)
    np.testing.assert_allclose(p2 - p1, np.tile([2.0, 1.0], (len(p1), 1)))
    # grid x = 2, 6, .., 78 lands at x + 2: only x <= 34 (9 columns) lands left of x = 40; all 16 rows stay inside
    assert p2[:, 0].max() < 40 and len(p1) == 9 * 16


class Recording(PassThrough):
    """The pass-through stage, keeping every record it saw."""

    def __init__(self) -> None:
        self.records: list[FrameRecord] = []

    def push(self, record: FrameRecord):
        self.records.append(record)
        return super().push(record)


def test_pair_motion_carries_both_flows(textures):
    """A back end reuses the source's flows: forward t-1 -> t and backward, at the input size."""
    stage = Recording()
    vo = Odometry(intrinsics=K_RENDER, motion=ClassicalMotion(INPUT), backend=stage)
    vo.track(render(textures, np.eye(4)), 0.0)
    (pose,) = vo.track(render(textures, pose_of([0.0, 0.01, 0.0], [0.05, 0.0, 0.25])), 0.1)
    first, second = stage.records
    assert first.pair is None and (first.index, second.index) == (0, 1)
    pair = second.pair
    assert pair.flow.shape == pair.flow_back.shape == (1, 2, *INPUT) and pair.flow.dtype == np.float32
    assert np.median(pair.flow[0, 0]) < -1.0 < 1.0 < np.median(pair.flow_back[0, 0])  # the two ways
    assert pair.uncertainty is None and pose.motion is pair.motion
    scale = INPUT[0] / SIZE[0]  # resized by 240/260, then centre-cropped
    assert second.intrinsics.fx == pytest.approx(K_RENDER[0] * scale) and second.image.shape == (1, 3, *INPUT)
