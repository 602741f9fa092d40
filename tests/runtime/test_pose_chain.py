"""Scale modes and pose chaining, against the official composition and the camera convention."""

import numpy as np
import pytest

from mvoformer.runtime import geometry as G
from mvoformer.runtime.pose_chain import PoseChain, ScaleMode, scale_step


def test_chain_equals_official_composition_in_camera_convention():
    rng = np.random.default_rng(0)
    motions = rng.normal(scale=[0.5, 0.1, 0.1, 0.02, 0.02, 0.02], size=(15, 6))
    chain = PoseChain(ScaleMode.NETWORK)
    poses = [chain.pose] + [chain.step(m) for m in motions]
    ref = G.ned_to_camera(G.compose_motions(motions))
    np.testing.assert_allclose(np.stack(poses), ref, atol=1e-12)


def test_forward_motion_in_ned_moves_along_camera_z():
    chain = PoseChain(ScaleMode.UNIT)
    pose = chain.step(np.array([0.3, 0, 0, 0, 0, 0]))
    np.testing.assert_allclose(pose[:3, 3], [0, 0, 1.0])


@pytest.mark.parametrize("mode,length,expected", [(ScaleMode.NETWORK, None, 5.0), (ScaleMode.UNIT, None, 1.0),
                                                  (ScaleMode.GT, 0.25, 0.25)])
def test_scale_modes(mode, length, expected):
    step = scale_step(np.array([3.0, 4.0, 0, 0.1, 0, 0]), mode, length)
    assert np.linalg.norm(step[:3]) == pytest.approx(expected)
    np.testing.assert_allclose(step[3:], [0.1, 0, 0])  # rotation untouched
    np.testing.assert_allclose(step[:3] / np.linalg.norm(step[:3]), [0.6, 0.8, 0])


def test_gt_mode_needs_a_length_and_zero_motion_stays_zero():
    with pytest.raises(ValueError, match="step length"):
        scale_step(np.ones(6), ScaleMode.GT)
    np.testing.assert_array_equal(scale_step(np.zeros(6), ScaleMode.UNIT)[:3], 0)


@pytest.mark.parametrize("mode", [ScaleMode.NETWORK, ScaleMode.GT])
def test_the_pose_after_some_motions_is_what_stepping_gives_and_the_chain_stays(mode):
    rng = np.random.default_rng(1)
    motions = rng.normal(scale=[0.5, 0.1, 0.1, 0.02, 0.02, 0.02], size=(8, 6))
    lengths = list(rng.uniform(0.5, 2.0, 8)) if mode is ScaleMode.GT else [None] * 8
    chain = PoseChain(mode)
    chain.step(motions[0], lengths[0])
    start = chain.pose
    ahead = chain.after(motions[1:], lengths[1:])
    assert np.array_equal(chain.pose, start)  # not stepped
    for m, n in zip(motions[1:], lengths[1:]):
        stepped = chain.step(m, n)
    np.testing.assert_allclose(ahead, stepped, atol=1e-12)
