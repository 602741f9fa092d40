"""Evaluation on synthetic trajectories with known answers: association, alignment, ATE, RPE, KITTI, TartanVO."""

from __future__ import annotations

import numpy as np
import pytest

from mvoformer.runtime import geometry as G
from mvoformer.runtime.evaluation import (EvaluationError, Similarity, associate, compare, evaluate,
                                          format_table, match_timestamps, umeyama)
from mvoformer.runtime.evaluation.evaluate import EvaluationConfig
from mvoformer.runtime.evaluation.kitti import KITTI_LENGTHS, kitti_metrics, segment_errors
from mvoformer.runtime.evaluation.metrics import pairs_by_frames, pairs_by_path, relative_errors
from mvoformer.runtime.evaluation.tartanvo import rescale_to_gt_motion
from mvoformer.runtime.trajectory import Trajectory


def wiggly_poses(n: int, seed: int = 0) -> np.ndarray:
    """A smooth 3-D camera path with turning orientation, (n, 4, 4)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 4 * np.pi, n)
    pos = np.stack([3 * np.cos(t), 2 * np.sin(1.3 * t), 0.5 * t], axis=1) + rng.normal(scale=0.01, size=(n, 3))
    rot = G.rotvec_to_matrix(np.stack([0.2 * np.sin(t), t / 3, 0.1 * np.cos(2 * t)], axis=1))
    return G.se3(rot, pos)


def evo_matching(stamps_1, stamps_2, max_diff):
    """evo's loop, written out: every stamp of 1 -> argmin over 2, kept within max_diff."""
    i1, i2 = [], []
    for i, s in enumerate(stamps_1):
        diffs = np.abs(stamps_2 - s)
        j = int(np.argmin(diffs))
        if diffs[j] <= max_diff:
            i1.append(i)
            i2.append(j)
    return np.array(i1), np.array(i2)


# ------------------------------------------------------------------------------------------ association


@pytest.mark.parametrize("seed", range(4))
def test_matching_equals_evo_loop_with_ties_and_duplicates(seed):
    rng = np.random.default_rng(seed)
    long = np.round(rng.uniform(0, 10, 400), 2)  # a 0.01 s grid: many duplicates
    long = np.concatenate([long, long[:20]])  # exact duplicate stamps, unsorted
    short = np.concatenate([np.round(rng.uniform(-0.5, 10.5, 150), 3), long[:10] + 0.005])  # exact midpoints too
    mine = match_timestamps(short, long, 0.01)
    ref = evo_matching(short, long, 0.01)
    np.testing.assert_array_equal(mine[0], ref[0])
    np.testing.assert_array_equal(mine[1], ref[1])


def test_associate_picks_the_shorter_trajectory_and_index_fallback():
    gt = Trajectory(np.tile(np.eye(4), (100, 1, 1)), 0.1 * np.arange(100))
    est = Trajectory(np.tile(np.eye(4), (10, 1, 1)), 0.1 * np.arange(10) * 3 + 0.004)
    a = associate(est, gt)
    assert a.by == "timestamps" and a.est_indices.tolist() == list(range(10))
    assert a.gt_indices.tolist() == [3 * k for k in range(10)]
    # with the estimate longer, evo matches every GT stamp into the estimate instead
    b = associate(gt, est)  # roles swapped: the "estimate" has 100 poses
    assert b.gt_indices.tolist() == list(range(10)) and b.est_indices.tolist() == [3 * k for k in range(10)]
    plain = Trajectory(np.tile(np.eye(4), (10, 1, 1)))
    assert associate(plain, est).by == "index"
    with pytest.raises(EvaluationError, match="pair by index, but the estimate has 10 poses and the ground truth 100"):
        associate(plain, gt)


def test_no_common_timestamps_names_both_ranges():
    gt = Trajectory(np.tile(np.eye(4), (5, 1, 1)), np.arange(5.0))
    est = Trajectory(np.tile(np.eye(4), (5, 1, 1)), 100 + np.arange(5.0))
    with pytest.raises(EvaluationError) as info:
        evaluate(est, gt)
    msg = str(info.value)
    assert "no common timestamps within 0.01 s" in msg
    assert "[100.000000, 104.000000] s" in msg and "[0.000000, 4.000000] s" in msg


def test_one_pose_and_degenerate_inputs():
    one = Trajectory(np.eye(4)[None], np.zeros(1))
    two = Trajectory(np.tile(np.eye(4), (2, 1, 1)), np.arange(2.0))
    with pytest.raises(EvaluationError, match="the estimate has 1 pose; an evaluation needs at least 2"):
        evaluate(one, two)
    still = Trajectory(np.tile(np.eye(4), (10, 1, 1)), np.arange(10.0))
    with pytest.raises(EvaluationError, match="alignment is degenerate"):
        evaluate(still, still)
    with pytest.raises(EvaluationError, match="positive integer"):
        EvaluationConfig(delta=1.5)


# -------------------------------------------------------------------------------------------- alignment


def test_sim3_transformed_gt_has_zero_error_and_inverse_scale():
    gt_poses = wiggly_poses(300)
    sim = Similarity(G.rotvec_to_matrix(np.array([[0.3, -1.1, 0.7]]))[0], np.array([4.0, -2.0, 9.0]), 0.25)
    gt = Trajectory(gt_poses, np.arange(300) * 0.05)
    est = gt.with_poses(sim.apply_poses(gt_poses))
    c = compare(est, gt)
    assert c.alignment.scale == pytest.approx(4.0, rel=1e-12)
    np.testing.assert_allclose(c.alignment.rotation, sim.rotation.T, atol=1e-12)
    s = c.summary()
    assert s["ate"]["max"] < 1e-9 and s["rotation_deg"]["max"] < 1e-5
    # RPE as evo_rpe computes it: on the estimate as it is, whose steps are a quarter of the truth's
    steps = np.linalg.norm(np.diff(gt_poses[:, :3, 3], axis=0), axis=1)
    np.testing.assert_allclose(c.rpe_trans, 0.75 * steps, rtol=1e-9)
    assert not s["rpe"]["aligned"] and s["rpe"]["rot_deg"]["max"] < 1e-5
    aligned = evaluate(est, gt, rpe_aligned=True)  # evo_rpe -as
    assert aligned["rpe"]["aligned"] and aligned["rpe"]["trans"]["max"] < 1e-9
    se3 = evaluate(est, gt, align="se3")
    assert se3["ate"]["rmse"] > 1.0  # a rigid alignment cannot undo the scale


def test_umeyama_recovers_a_known_similarity():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(50, 3))
    r = G.rotvec_to_matrix(np.array([[2.5, 0.4, -0.3]]))[0]
    y = 1.7 * x @ r.T + np.array([1.0, 2.0, 3.0])
    s = umeyama(x, y, with_scale=True)
    np.testing.assert_allclose(s.rotation, r, atol=1e-12)
    assert s.scale == pytest.approx(1.7) and np.linalg.det(s.rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(s.apply_points(x), y, atol=1e-12)


@pytest.mark.parametrize("align, fitted", [("none", 0), ("se3", 6), ("sim3", 7)])
def test_gaussian_noise_gives_the_predicted_ate(align, fitted):
    """Position noise N(0, sigma^2 I): |e|^2 / sigma^2 ~ chi^2_3, so E[rmse^2] = 3 sigma^2 (1 - k/3N) with k
    fitted alignment parameters, and E[mean] = 2 sqrt(2/pi) sigma. Tolerances: 5 standard errors."""
    n, sigma = 20000, 0.05
    rng = np.random.default_rng(7)
    gt_poses = wiggly_poses(n)
    noisy = gt_poses.copy()
    noisy[:, :3, 3] += rng.normal(scale=sigma, size=(n, 3))
    gt = Trajectory(gt_poses)
    r = evaluate(gt.with_poses(noisy), gt, align=align)
    mse = r["ate"]["rmse"] ** 2 / sigma**2
    assert abs(mse - 3.0 * (1 - fitted / (3 * n))) < 5 * np.sqrt(6.0 / n)  # Var(chi^2_3) = 6
    chi3_mean, chi3_var = 2 * np.sqrt(2 / np.pi), 3 - 8 / np.pi
    assert abs(r["ate"]["mean"] / sigma - chi3_mean) < 5 * np.sqrt(chi3_var / n) + fitted / n
    assert r["ate"]["sse"] == pytest.approx(r["ate"]["rmse"] ** 2 * n, rel=1e-9)


# -------------------------------------------------------------------------------------------------- RPE


def test_pairs_by_frames_and_path():
    assert pairs_by_frames(7, 3).tolist() == [[0, 3], [3, 6]]
    pos = np.zeros((8, 3))
    pos[:, 0] = [0, 1, 2, 3, 4.5, 5, 6, 7]
    # from pose 0, keep an index each time the path since the last kept one reaches 2 m
    assert pairs_by_path(pos, 2.0).tolist() == [[0, 2], [2, 4], [4, 7]]
    assert pairs_by_path(pos, 100.0).shape == (0, 2)


def test_rpe_of_a_known_per_frame_error():
    """Every estimated motion is the GT motion followed by a fixed extra motion D: RPE(delta 1) = |t(D)|."""
    gt_poses = wiggly_poses(50)
    d = G.se3(G.rotvec_to_matrix(np.array([[0.0, 0.02, 0.0]])), np.array([[0.03, 0.0, 0.04]]))[0]
    motions = np.linalg.inv(gt_poses[:-1]) @ gt_poses[1:]
    est_poses = [gt_poses[0]]
    for m in motions:
        est_poses.append(est_poses[-1] @ m @ d)
    t, r = relative_errors(np.array(est_poses), gt_poses, pairs_by_frames(50, 1))
    np.testing.assert_allclose(t, 0.05, atol=1e-9)
    np.testing.assert_allclose(r, np.degrees(0.02), atol=1e-7)


# ------------------------------------------------------------------------------------------------ KITTI


def straight_drive(n: int) -> np.ndarray:
    """n poses 1 m apart along z (the KITTI forward axis), identity orientation."""
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 2, 3] = np.arange(n, dtype=np.float64)
    return poses


def expected_segments(n: int):
    """Starts every 10 frames; GT distance = index, so a segment of L ends at i + L + 1 (first dist > i + L)."""
    for length in KITTI_LENGTHS:
        for first in range(0, n, 10):
            if first + int(length) + 1 < n:
                yield first, length, int(length) + 1


def test_kitti_t_rel_with_a_constant_scale_drift():
    n, eps = 1000, 0.02
    gt = straight_drive(n)
    est = gt.copy()
    est[:, :3, 3] *= 1 + eps  # every metre is estimated 2 % too long
    segs = list(expected_segments(n))
    expected = 100 * np.mean([eps * frames / length for _, length, frames in segs])
    m = kitti_metrics(est, gt)
    assert m["segments"] == len(segs)
    assert m["t_rel_percent"] == pytest.approx(expected, rel=1e-9)
    assert m["r_rel_deg_per_100m"] == pytest.approx(0.0, abs=1e-9)
    r = evaluate(Trajectory(est), Trajectory(gt), align="none")
    assert r["kitti"]["t_rel_percent"] == pytest.approx(expected, rel=1e-9)


def test_kitti_r_rel_with_a_constant_heading_drift():
    n, theta = 1000, 1e-4  # rad of yaw added per frame
    gt = straight_drive(n)
    step = G.se3(G.rotvec_to_matrix(np.array([[0.0, theta, 0.0]])), np.array([[0.0, 0.0, 1.0]]))[0]
    est = [np.eye(4)]
    for _ in range(n - 1):
        est.append(est[-1] @ step)
    m = kitti_metrics(np.array(est), gt)
    segs = list(expected_segments(n))
    expected = np.degrees(np.mean([theta * frames / length for _, length, frames in segs])) * 100
    assert m["r_rel_deg_per_100m"] == pytest.approx(expected, rel=1e-6)
    assert segment_errors(np.array(est), gt)[:3, :2].tolist() == [[0, 100], [0, 200], [0, 300]]


def test_kitti_metrics_absent_on_short_paths():
    assert kitti_metrics(straight_drive(50), straight_drive(50)) is None


# --------------------------------------------------------------------------------------------- TartanVO


def test_tartanvo_scale_restores_gt_motion_norms():
    gt_poses = wiggly_poses(200)
    rng = np.random.default_rng(3)
    motions = np.linalg.inv(gt_poses[:-1]) @ gt_poses[1:]
    est = [gt_poses[0]]
    for m in motions:  # correct directions, random per-frame scale: a monocular estimate
        m = m.copy()
        m[:3, 3] *= rng.uniform(0.1, 3.0)
        est.append(est[-1] @ m)
    est = np.array(est)
    fixed = rescale_to_gt_motion(est, gt_poses)
    np.testing.assert_allclose(fixed, gt_poses, atol=1e-9)
    gt = Trajectory(gt_poses, np.arange(200.0))
    assert evaluate(gt.with_poses(est), gt, tartanvo_scale=True)["ate"]["max"] < 1e-8
    assert evaluate(gt.with_poses(est), gt)["ate"]["rmse"] > 0.1


def test_conventions_are_reconciled_and_table_prints():
    gt_poses = wiggly_poses(100)
    gt = Trajectory(gt_poses, np.arange(100.0), "camera")
    est = Trajectory(G.camera_to_ned(gt_poses), np.arange(100.0), "ned")
    r = evaluate(est, gt, align="none")
    assert r["ate"]["max"] < 1e-12 and r["rotation_deg"]["max"] < 1e-5 and r["warnings"] == []
    body = Trajectory(gt_poses, np.arange(100.0), "body")
    assert "mix frames" in evaluate(body, gt)["warnings"][0]
    table = format_table(r, "est.txt", "gt.txt")
    assert "ATE (m)" in table and "RPE trans (m)" in table and "100 pose pairs" in table


def test_sim3_removes_a_global_scale_error_from_t_rel():
    gt_poses = wiggly_poses(600)
    gt_poses[:, :3, 3] *= 40.0  # a path of a few km
    est = gt_poses.copy()
    est[:, :3, 3] *= 0.5
    gt = Trajectory(gt_poses)
    se3 = evaluate(gt.with_poses(est), gt, align="se3")["kitti"]
    sim3 = evaluate(gt.with_poses(est), gt, align="sim3")["kitti"]
    assert se3["t_rel_percent"] > 10.0 and sim3["t_rel_percent"] < 1e-6
    assert se3["r_rel_deg_per_100m"] == pytest.approx(sim3["r_rel_deg_per_100m"], abs=1e-9)


def test_rotation_error_is_well_posed_on_a_straight_path():
    """A straight drive leaves the roll about its axis to the position alignment's whim; the orientation
    error aligns the orientations themselves, so a constant roll offset of the estimate reads zero."""
    from mvoformer.runtime import geometry as G
    from mvoformer.runtime.evaluation.metrics import rotation_errors_deg

    n = 30
    gt = G.se3(np.repeat(np.eye(3)[None], n, 0), np.stack([np.zeros(n), np.zeros(n), np.arange(n, dtype=float)], 1))
    roll = G.rotvec_to_matrix(np.array([[0.0, 0.0, 2.0]]))[0]  # 115 deg about the path axis
    est = gt.copy()
    est[:, :3, :3] = roll @ est[:, :3, :3]
    np.testing.assert_allclose(rotation_errors_deg(est, gt), 0.0, atol=1e-6)
    wobble = est.copy()
    wobble[5, :3, :3] = wobble[5, :3, :3] @ G.rotvec_to_matrix(np.array([[0.0, np.radians(3.0), 0.0]]))[0]
    errors = rotation_errors_deg(wobble, gt)
    assert errors[5] == pytest.approx(3.0, abs=0.2) and np.median(errors) < 0.2
