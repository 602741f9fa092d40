"""The window's bundle adjustment: exact observations pull perturbed keyframes back to the truth with the
oldest held (and its distance to the next), without landmarks the network's motions alone place the
keyframes, and the speed prior carries the scale across a step no landmark links."""

import gtsam
import numpy as np

from mvoformer.runtime import geometry as G
from mvoformer.runtime.backend import geometry as V
from mvoformer.runtime.backend.keyframes import Keyframe
from mvoformer.runtime.backend import window as W
from mvoformer.runtime.backend.window import WindowConfig, adjust, network_prior_covariance, speed_factor

K = np.array([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])


def pose(rotvec, t) -> np.ndarray:
    return G.se3(G.rotvec_to_matrix(np.asarray(rotvec, float)[None]), np.asarray(t, float)[None])[0]


def window(truth: list[np.ndarray], points: np.ndarray, network: list[np.ndarray]) -> list[Keyframe]:
    kfs = []
    for a, p in enumerate(truth):
        cw = V.world_to_camera(p)
        xy = V.project(points @ cw[:3, :3].T + cw[:3, 3], K)
        ids = np.arange(points.shape[0])
        kfs.append(Keyframe(a, p.copy(), ids, xy, np.ones(ids.size), network[a], 1))
    return kfs


def test_exact_observations_restore_perturbed_keyframes_and_landmarks():
    rng = np.random.default_rng(0)
    points = np.c_[rng.uniform(-4, 4, 120), rng.uniform(-2, 2, 120), rng.uniform(5, 25, 120)]
    truth = [pose([0.0, 0.01 * a, 0.0], [0.1 * a, 0.0, 0.8 * a]) for a in range(5)]
    network = [np.eye(4)] + [np.linalg.inv(truth[a - 1]) @ truth[a] for a in range(1, 5)]
    kfs = window(truth, points, network)
    for kf in kfs[2:]:  # the free keyframes start 1 deg and 10 cm off
        kf.pose = kf.pose @ pose([0.0, 0.017, 0.0], [0.1, 0.0, 0.0])
    landmarks = {i: p + rng.normal(0, 0.2, 3) for i, p in enumerate(points)}
    done = adjust(kfs, landmarks, K, px=1.0, scale=1.0, config=WindowConfig(iterations=20))
    assert done["points"] == 120 and done["observations"] == 600
    for kf, p in zip(kfs, truth):
        np.testing.assert_allclose(kf.pose, p, atol=1e-4)
    np.testing.assert_allclose(np.stack([landmarks[i] for i in range(120)]), points, atol=1e-2)
    np.testing.assert_array_equal(kfs[0].pose, truth[0])  # the gauge: held exactly
    np.testing.assert_allclose(kfs[1].pose, truth[1], atol=1e-9)


def test_held_one_corrects_the_second_keyframe_at_its_distance_held_two_keeps_it():
    rng = np.random.default_rng(1)
    points = np.c_[rng.uniform(-4, 4, 120), rng.uniform(-2, 2, 120), rng.uniform(5, 25, 120)]
    truth = [pose([0.0, 0.01 * a, 0.0], [0.1 * a, 0.0, 0.8 * a]) for a in range(5)]
    network = [np.eye(4)] + [np.linalg.inv(truth[a - 1]) @ truth[a] for a in range(1, 5)]
    wrong = truth[1] @ pose([0.0, 0.017, 0.0], [0.0, 0.0, 0.0])
    swing = G.rotvec_to_matrix(np.array([[0.0, 0.05, 0.0]]))[0]  # 3 deg about the first keyframe, same distance
    wrong[:3, 3] = swing @ truth[1][:3, 3]
    for held, expected in ((1, truth[1]), (2, wrong)):
        kfs = window(truth, points, network)
        kfs[1].pose = wrong.copy()
        landmarks = {i: p.copy() for i, p in enumerate(points)}
        adjust(kfs, landmarks, K, px=1.0, scale=1.0, config=WindowConfig(iterations=30, held=held))
        np.testing.assert_array_equal(kfs[0].pose, truth[0])
        np.testing.assert_allclose(kfs[1].pose, expected, atol=1e-4)
        np.testing.assert_allclose(np.linalg.norm(kfs[1].pose[:3, 3]), np.linalg.norm(truth[1][:3, 3]), rtol=1e-4)


def test_without_landmarks_the_network_prior_places_the_keyframes():
    step = pose([0.0, 0.02, 0.0], [0.0, 0.0, 1.0])
    truth = [np.eye(4), step, step @ step, step @ step @ step]
    kfs = window(truth, np.zeros((0, 3)), [np.eye(4), step, step, step])
    kfs[2].pose = kfs[2].pose @ pose([0.0, 0.05, 0.0], [0.5, 0.0, 0.3])
    kfs[3].pose = kfs[2].pose @ step
    # the speed prior off: it would hold the steps at the held first one's speed (tested below)
    adjust(kfs, {}, K, px=1.0, scale=2.0, config=WindowConfig(iterations=50, speed_sigma=0.0))
    # at scale 2 the network's unit step is 2 long: keyframes 2 and 3 follow the measured motions
    for a in (2, 3):
        rel = np.linalg.inv(kfs[a - 1].pose) @ kfs[a].pose
        np.testing.assert_allclose(rel[:3, :3], step[:3, :3], atol=1e-6)
        np.testing.assert_allclose(rel[:3, 3], 2.0 * step[:3, 3], atol=1e-5)


def test_the_prior_is_long_along_the_direction_and_tight_across():
    config = WindowConfig(prior_rot_deg=1.0, prior_dir_deg=10.0, prior_len=0.5)
    cov = network_prior_covariance(np.array([0.0, 0.0, 2.0]), 2.0, frames=4, config=config)
    np.testing.assert_allclose(np.diag(cov[:3, :3]), np.radians(1.0) ** 2 * 4)
    np.testing.assert_allclose(cov[5, 5], (0.5 * 2.0) ** 2)  # along z, the direction
    np.testing.assert_allclose(cov[3, 3], (2.0 * np.tan(np.radians(10.0))) ** 2)  # across
    assert np.allclose(cov[3:, 3:], cov[3:, 3:].T) and np.all(np.linalg.eigvalsh(cov) > 0)


def test_a_landmark_prior_holds_the_depth_a_short_baseline_leaves_loose():
    """Two keyframes 5 cm apart see points 15-25 m away through 0.3 px of noise: their depths are barely
    determined (the rays meet at about 0.15 deg), and landmarks that start 20 % too far end far off;
    a prior at the truth, long along the ray as `_keep_departing` makes it, brings them back."""
    rng = np.random.default_rng(1)
    points = np.c_[rng.uniform(-4, 4, 80), rng.uniform(-2, 2, 80), rng.uniform(15, 25, 80)]
    truth = [pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]), pose([0.0, 0.0, 0.0], [0.05, 0.0, 0.0])]
    network = [np.eye(4), np.linalg.inv(truth[0]) @ truth[1]]

    def depth_error(priors) -> float:
        kfs = window(truth, points, network)
        for kf in kfs:
            kf.xy = kf.xy + rng.normal(0, 0.3, kf.xy.shape)
        landmarks = {i: 1.2 * p for i, p in enumerate(points)}  # 20 % too far along the first ray
        adjust(kfs, landmarks, K, px=1.0, scale=1.0, config=WindowConfig(iterations=20), priors=priors)
        found = np.stack([landmarks[i] for i in range(len(points))])
        return float(np.median(np.abs(np.linalg.norm(found, axis=1) / np.linalg.norm(points, axis=1) - 1)))

    priors = {}
    for i, p in enumerate(points):
        ray = p / np.linalg.norm(p)
        depth = float(np.linalg.norm(p))
        across = depth * 0.5 / K[0, 0]
        along = 3.0 * across / np.sin(np.radians(2.0))  # as if a wider baseline had left: about 0.9 m at 20 m
        priors[i] = (p.copy(), across ** 2 * (np.eye(3) - np.outer(ray, ray)) + along ** 2 * np.outer(ray, ray))
    free, held = depth_error(None), depth_error(priors)
    assert free > 0.1, free  # measured 0.35: the observations alone cannot say where along the rays
    assert held < 0.03, held  # measured 0.009


def test_the_speed_factor_is_the_log_ratio_of_the_steps_speeds_with_exact_jacobians():
    rng = np.random.default_rng(2)
    # 2 m over 2 frames, then 3 m over 1 frame: speeds 1 and 3 m per frame
    poses = [gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(0, 0.3, 3)), t) for t in ([0, 0, 0], [0, 0, 2.0], [0, 3.0, 2.0])]
    values = gtsam.Values()
    for i, p in enumerate(poses):
        values.insert(i, p)
    factor = speed_factor((0, 1, 2), (2, 1), sigma=0.05, huber=1.5)
    np.testing.assert_allclose(factor.unwhitenedError(values), [np.log(3.0)], rtol=1e-12)
    # its error function under a unit noise model, so the linearisation is the Jacobian itself
    unit = gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(1), [0, 1, 2], W._speed_error((2, 1)))
    jacobian = unit.linearize(values).jacobian()[0]
    numeric = np.zeros((1, 18))
    for i in range(3):
        for j in range(6):
            d = np.zeros(6)
            d[j] = 1e-6
            moved = [gtsam.Values(values), gtsam.Values(values)]
            moved[0].update(i, poses[i].retract(d))
            moved[1].update(i, poses[i].retract(-d))
            numeric[0, 6 * i + j] = (factor.unwhitenedError(moved[0])[0] - factor.unwhitenedError(moved[1])[0]) / 2e-6
    np.testing.assert_allclose(jacobian, numeric, atol=1e-7)


def test_the_speed_prior_carries_the_scale_across_a_step_no_landmark_links():
    """Four keyframes 1 m apart on a line; landmarks link the first three, and the network says the last
    step is 1.6 m: the network's loose length prior alone leaves it there, the speed prior brings it back."""
    rng = np.random.default_rng(3)
    points = np.c_[rng.uniform(-4, 4, 100), rng.uniform(-2, 2, 100), rng.uniform(6, 20, 100)]
    truth = [pose([0.0, 0.0, 0.0], [0.0, 0.0, float(a)]) for a in range(4)]
    network = [np.eye(4)] + [np.linalg.inv(truth[a - 1]) @ truth[a] for a in range(1, 4)]
    network[3] = pose([0.0, 0.0, 0.0], [0.0, 0.0, 1.6])

    def last_step(speed_sigma: float) -> float:
        kfs = window(truth, points, network)
        kfs[3].ids, kfs[3].xy, kfs[3].weight = kfs[3].ids[:0], kfs[3].xy[:0], kfs[3].weight[:0]
        kfs[3].pose = kfs[2].pose @ network[3]
        landmarks = {i: p.copy() for i, p in enumerate(points)}
        adjust(kfs, landmarks, K, px=1.0, scale=1.0, config=WindowConfig(iterations=30, speed_sigma=speed_sigma),
               priors=None)
        return float(np.linalg.norm(kfs[3].pose[:3, 3] - kfs[2].pose[:3, 3]))

    assert abs(last_step(0.0) - 1.6) < 0.01, last_step(0.0)
    assert abs(last_step(0.03) - 1.0) < 0.02, last_step(0.03)
