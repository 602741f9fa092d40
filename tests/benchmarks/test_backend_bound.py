"""benchmarks/backend_bound.py: the batch adjustment recovers exact geometry, its track log is the default
back end's run unchanged, and the spread and per-frame truth are what they say."""

from __future__ import annotations

import numpy as np
import pytest

from mvoformer.runtime import geometry as G
from mvoformer.runtime.backend import geometry as V
from mvoformer.runtime.backend.stage import BackendConfig
from mvoformer.runtime.trajectory import Trajectory

from benchmarks import backend_bound as bb
from benchmarks import backend_sensitivity as bs
from benchmarks._accuracy_methods import score

K = np.array([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])


def _drive(n: int = 10) -> np.ndarray:
    """(n, 4, 4) a camera driving forward 1 m per frame while turning 2 deg per frame."""
    poses = np.tile(np.eye(4), (n, 1, 1))
    for f in range(n):
        poses[f, :3, :3] = G.rotvec_to_matrix(np.array([[0.0, np.radians(2.0 * f), 0.0]]))[0]
        poses[f, :3, 3] = [0.1 * f ** 1.5, 0.02 * f, 1.0 * f]
    return poses


def _exact_tracks(poses: np.ndarray, points: np.ndarray) -> dict:
    obs = {}
    for f, pose in enumerate(poses):
        xy = V.project((points - pose[:3, 3]) @ pose[:3, :3], K)
        seen = (V.depths(pose, points) > 0) & (xy[:, 0] >= 0) & (xy[:, 0] < 320) & (xy[:, 1] >= 0) & (xy[:, 1] < 240)
        for i in np.flatnonzero(seen):
            obs.setdefault(int(i), []).append((f, xy[i]))
    return obs


def test_exact_tracks_from_a_wrong_start_give_back_the_truth():
    truth = _drive()
    rng = np.random.default_rng(3)
    points = rng.uniform([-15, -4, 12], [25, 4, 60], (300, 3))
    start = truth.copy()
    start[2:, :3, 3] += rng.normal(0, 0.05, (len(truth) - 2, 3))  # the gauge (pose 0, distance 0-1) is the truth's
    start[1:, :3, :3] = start[1:, :3, :3] @ G.rotvec_to_matrix(np.array([[0.01, -0.02, 0.005]]))[0]
    poses, landmarks = bb.batch_adjust(_exact_tracks(truth, points), start, K, 320)
    assert landmarks > 200
    assert np.abs(poses[:, :3, 3] - truth[:, :3, 3]).max() < 1e-5
    assert np.abs(poses[:, :3, :3] - truth[:, :3, :3]).max() < 1e-6


def test_step_spread_is_the_largest_over_the_smallest_stretch_ratio():
    truth = _drive(21)
    est = truth.copy()
    steps = np.diff(truth[:, :3, 3], axis=0)
    steps[10:] *= 1.1  # the second half 10 % long
    est[1:, :3, 3] = np.cumsum(steps, axis=0)
    assert bb.step_spread(est, truth, parts=2) == pytest.approx(1.1, rel=1e-12)
    assert bb.step_spread(truth, truth) == pytest.approx(1.0, rel=1e-12)


def test_ground_truth_per_frame_needs_every_frame():
    gt = Trajectory(_drive(5), np.arange(5) * 0.1, "camera")
    got = bb.ground_truth_per_frame(gt, np.array([0.0, 0.2, 0.401]), 0.01)
    assert np.array_equal(got, np.asarray(gt.poses)[[0, 2, 4]])
    assert bb.ground_truth_per_frame(gt, np.array([0.0, 0.25]), 0.01) is None


def test_the_logged_back_end_is_the_default_one(recorded):
    seq, records = recorded
    m = bb.measure(records, seq.ground_truth, seq.timestamps, 0.01)
    expected = score(bs.replay(records, BackendConfig()), seq.ground_truth, 0.01)[0]["ate_sim3_m"]
    assert m["backend_ate_m"] == expected  # logging the tracks changes nothing the back end does
    assert m["landmarks"] > 50 and m["batch_ate_m"] is not None and m["batch_ate_m"] >= 0
    assert m["batch_spread"] >= 1.0 and m["frames"] == len(seq)
    assert "batch from the truth" in bb.line(seq.name, {**m, "target_m": 0.1})
