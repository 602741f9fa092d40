"""The classical baseline (benchmarks/classical.py): analytic two-view cases, conventions, CLI, KITTI clip."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from mvoformer.runtime import geometry as G
from mvoformer.runtime.datasets import read_dataset
from mvoformer.runtime.evaluation import evaluate
from mvoformer.runtime.trajectory import Trajectory, read_trajectory, write_kitti, write_tum

from benchmarks import classical

# A corridor in camera-1 coordinates (x right, y down, z forward): (normal n, offset d) with n.X = d for
# walls at x = +-2, floor y = 1.5, ceiling y = -1.5 and an end wall z = 8, each with two texture axes.
PLANES = [((1, 0, 0), -2.0, (2, 1)), ((1, 0, 0), 2.0, (2, 1)), ((0, 1, 0), 1.5, (0, 2)),
          ((0, 1, 0), -1.5, (0, 2)), ((0, 0, 1), 8.0, (0, 1))]
TEXELS_PER_M = 40.0
SIZE = (260, 400)  # rendered (height, width): resized by 240/260 and centre-cropped to INPUT
INPUT = (240, 320)
K_RENDER = (300.0, 300.0, 199.5, 129.5)


def noise_texture(rng: np.random.Generator, size: int = 1024) -> np.ndarray:
    """Multi-octave value noise in [0, 255]: texture at every scale, so the flow has gradients everywhere."""
    tex = np.zeros((size, size), np.float32)
    for cells in (8, 16, 32, 64, 128, 256):
        octave = cv2.resize(rng.uniform(-1, 1, (cells, cells)).astype(np.float32), (size, size),
                            interpolation=cv2.INTER_CUBIC)
        tex += octave * (cells ** -0.3)
    return cv2.normalize(tex, None, 0, 255, cv2.NORM_MINMAX)


@pytest.fixture(scope="module")
def textures() -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    return [noise_texture(rng) for _ in PLANES]


def render(textures: list[np.ndarray], pose: np.ndarray) -> np.ndarray:
    """Ray-cast the corridor from a camera with ``pose`` (4, 4) camera-to-world (world = camera 1)
    -> (H, W, 3) BGR uint8."""
    fx, fy, cx, cy = K_RENDER
    h, w = SIZE
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1) @ pose[:3, :3].T  # (H, W, 3) world
    origin = pose[:3, 3]
    best_t = np.full((h, w), np.inf)
    image = np.zeros((h, w), np.float32)
    for (normal, offset, axes), tex in zip(PLANES, textures):
        n = np.asarray(normal, dtype=np.float64)
        denom = rays @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (offset - origin @ n) / denom
        hit = (t > 1e-6) & (t < best_t)
        points = origin + t[..., None] * rays  # (H, W, 3)
        a, b = (points[..., i] * TEXELS_PER_M + tex.shape[0] / 2 for i in axes)
        sample = cv2.remap(tex, a.astype(np.float32), b.astype(np.float32), cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REFLECT)
        image = np.where(hit, sample, image)
        best_t = np.where(hit, t, best_t)
    grey = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)


def pose_of(rotvec_cam, centre) -> np.ndarray:
    """(4, 4) camera-to-world of camera 2 in camera 1's frame (camera convention)."""
    return G.se3(G.rotvec_to_matrix(np.asarray(rotvec_cam, float)[None]), np.asarray(centre, float)[None])[0]


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def rotation_error_deg(r_est: np.ndarray, r_true: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(G.matrix_to_rotvec((r_true.T @ r_est)[None])[0])))


def two_view(textures, pose_2: np.ndarray, method: str = "msac"):
    vo = classical.ClassicalVO(K_RENDER, input_size=INPUT, config=classical.ClassicalConfig(method=method))
    first = vo.track(render(textures, np.eye(4)), 0.0)
    second = vo.track(render(textures, pose_2), 0.1)
    return vo, first, second


def test_relative_motion_direction_and_ned_convention():
    """recoverPose's (R, t) maps camera-1 coordinates to camera 2's: camera 2 sits at -R^T t in camera 1."""
    pose_2 = pose_of([0.02, -0.05, 0.01], [0.1, -0.2, 1.0])
    r, t = pose_2[:3, :3].T, -pose_2[:3, :3].T @ pose_2[:3, 3]  # x_2 = R x_1 + t
    motion = classical.relative_motion_ned(r, t)
    np.testing.assert_allclose(motion[:3], G.NED_FROM_CAM @ pose_2[:3, 3], atol=1e-12)
    np.testing.assert_allclose(motion[3:], G.NED_FROM_CAM @ [0.02, -0.05, 0.01], atol=1e-12)
    assert motion[0] == pytest.approx(1.0)  # forward (camera +z) is NED +x


# Measured at OpenCV 5.1: msac 0.02 deg / 0.36 deg, ransac (unrefined minimal sample) 0.07 deg / 2.2 deg.
@pytest.mark.parametrize("method,max_direction_deg", [("msac", 3.0), ("ransac", 5.0)])
def test_general_motion_recovers_rotation_and_translation_direction(textures, method, max_direction_deg):
    rotvec, centre = np.array([0.01, 0.03, -0.005]), np.array([0.05, -0.02, 0.25])
    vo, first, second = two_view(textures, pose_of(rotvec, centre), method)
    est = vo.last
    assert est.degenerate is None and est.inliers > 1000, vo.stats.summary()
    np.testing.assert_allclose(first.matrix, np.eye(4), atol=1e-12)
    assert rotation_error_deg(second.matrix[:3, :3], G.rotvec_to_matrix(rotvec[None])[0]) < 0.5
    assert angle_deg(second.matrix[:3, 3], centre) < max_direction_deg
    assert np.linalg.norm(second.matrix[:3, 3]) == pytest.approx(1.0)  # network scale: recoverPose's unit step
    # the raw motion is in NED: forward motion is +x, and it matches the camera pose through PoseChain
    assert second.motion[0] > 0.9
    assert angle_deg(second.motion[:3], G.NED_FROM_CAM @ centre) < max_direction_deg
    np.testing.assert_allclose(second.motion[3:], G.NED_FROM_CAM @ rotvec, atol=np.radians(0.5))  # rotvec in NED


def test_static_pair_is_degenerate_with_no_motion(textures):
    vo, _, second = two_view(textures, np.eye(4))
    assert vo.last.degenerate is classical.Degenerate.NO_PARALLAX
    assert vo.last.parallax_px < 0.1
    np.testing.assert_array_equal(second.motion[:3], 0.0)
    assert np.degrees(np.linalg.norm(second.motion[3:])) < 0.05
    np.testing.assert_allclose(second.matrix, np.eye(4), atol=1e-3)
    assert vo.stats.summary()["degenerate_by_reason"] == {"no_parallax": 1}


def test_pure_rotation_keeps_the_rotation_only_estimate(textures):
    rotvec = np.array([0.0, 0.04, 0.01])  # 2.4 deg yaw, a little roll, no translation
    vo, _, second = two_view(textures, pose_of(rotvec, [0, 0, 0]))
    assert vo.last.degenerate is classical.Degenerate.NO_PARALLAX
    np.testing.assert_array_equal(second.matrix[:3, 3], 0.0)
    assert rotation_error_deg(second.matrix[:3, :3], G.rotvec_to_matrix(rotvec[None])[0]) < 0.5


def test_few_points_never_crash():
    k = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    p = np.random.default_rng(0).uniform(0, 300, (10, 2))
    est = classical.estimate_pair(p, p + 5.0, k)
    assert est.degenerate is classical.Degenerate.FEW_POINTS and np.all(np.isfinite(est.motion))
    est = classical.estimate_pair(np.zeros((0, 2)), np.zeros((0, 2)), k)
    np.testing.assert_array_equal(est.motion, 0.0)


@pytest.mark.parametrize("kind", ["black", "noise"])
def test_textureless_and_random_frames_never_crash(kind):
    rng = np.random.default_rng(1)
    frames = [np.zeros(SIZE, np.uint8)] * 2 if kind == "black" else \
        [rng.integers(0, 256, SIZE, dtype=np.uint8) for _ in range(2)]  # no consistent flow between them
    vo = classical.ClassicalVO(K_RENDER, input_size=INPUT)
    poses = [vo.track(f) for f in frames]
    assert vo.last.degenerate is not None and np.all(np.isfinite(poses[1].matrix))
    np.testing.assert_array_equal(poses[1].motion[:3], 0.0)


def test_forward_backward_check_drops_inconsistent_flow():
    h, w = 64, 80
    fw = np.zeros((h, w, 2), np.float32)
    fw[...] = (2.0, 1.0)
    bw = -fw.copy()
    bw[:, 40:] = (3.0, 0.0)  # landing points in the right half come back elsewhere
    p1, p2 = classical.correspondences(fw, bw, 4, 1.0)
    np.testing.assert_allclose(p2 - p1, np.tile([2.0, 1.0], (len(p1), 1)))
    # grid x = 2, 6, .., 78 lands at x + 2: only x <= 34 (9 columns) lands left of x = 40; all 16 rows stay inside
    assert p2[:, 0].max() < 40 and len(p1) == 9 * 16


def make_clip(textures, folder: Path, n: int = 4) -> Trajectory:
    """n frames of a forward drive with a slow yaw, written as 000000.png ...; returns the GT."""
    folder.mkdir()
    poses = [pose_of([0.0, 0.01 * i, 0.0], [0.03 * i * i, 0.0, 0.3 * i]) for i in range(n)]  # a curve: Sim(3) needs one
    for i, pose in enumerate(poses):
        cv2.imwrite(str(folder / f"{i:06d}.png"), render(textures, pose))
    return Trajectory(np.stack(poses), np.arange(n) / 10.0, "camera")


def make_runner() -> CliRunner:
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:
        return CliRunner()


def test_cli_writes_a_tum_file_and_evaluates(textures, tmp_path):
    gt = make_clip(textures, tmp_path / "frames")
    write_tum(tmp_path / "gt.txt", gt)
    out = tmp_path / "est.txt"
    k = ",".join(str(v) for v in K_RENDER)
    result = make_runner().invoke(classical.app, [str(tmp_path / "frames"), "--intrinsics", k, "--fps", "10",
                                                  "--input-size", "240x320", "--output", str(out),
                                                  "--gt", str(tmp_path / "gt.txt"), "--json", str(tmp_path / "r.json")])
    assert result.exit_code == 0, result.output
    text = out.read_text()
    assert "# method: classical" in text and "# scale: network" in text and "# convention: camera" in text
    rows = [line.split() for line in text.splitlines() if not line.startswith("#")]
    assert len(rows) == 4 and all(len(r) == 8 for r in rows)
    est = read_trajectory(out)
    np.testing.assert_allclose(est.timestamps, [0.0, 0.1, 0.2, 0.3])
    steps = np.diff(est.positions, axis=0)
    assert est.convention == "camera"
    np.testing.assert_allclose(np.linalg.norm(steps, axis=1), 1.0, atol=1e-6)  # unit steps (network scale)
    for step, gt_step in zip(steps, np.diff(gt.positions, axis=0)):
        assert angle_deg(step, gt_step) < 3.0 and step[2] > 0.85  # forward along the curve: camera +z
    assert "ATE, per-frame GT scale (TartanVO protocol)" in result.stdout and "0 degenerate" in result.stdout
    assert evaluate(est, gt, tartanvo_scale=True)["ate"]["rmse"] < 0.01
    record = json.loads((tmp_path / "r.json").read_text())
    assert record["stats"]["pairs"] == 3 and record["evaluation"]["tartanvo_scale"]["ate"]["rmse"] < 0.01
    assert {"date", "machine", "commit"} <= set(record["provenance"])


def test_gt_scale_mode_takes_the_ground_truth_step_lengths(textures, tmp_path):
    gt = make_clip(textures, tmp_path / "frames")
    trajectory, motions, stats = classical.run_classical(tmp_path / "frames", K_RENDER, scale="gt", ground_truth=gt,
                                                         input_size=INPUT, fps=10)
    gt_steps = np.linalg.norm(np.diff(gt.positions, axis=0), axis=1)
    np.testing.assert_allclose(np.linalg.norm(np.diff(trajectory.positions, axis=0), axis=1), gt_steps, rtol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(motions[:, :3], axis=1), 1.0)  # the raw motions keep unit length
    assert stats.frames == 4 and stats.pairs == 3 and stats.skipped == 0
    assert evaluate(trajectory, gt, align="se3")["ate"]["rmse"] < 0.01  # metric without any scale fit


@pytest.mark.parametrize("args,message", [
    (["--intrinsics", "300,300,160"], "--intrinsics needs 4 comma-separated numbers"),
    (["--intrinsics", "-300,300,160,120"], "focal lengths must be positive"),
    (["--intrinsics", "300,300,160,120", "--scale", "gt"], "scale mode 'gt' needs ground truth"),
    ([], "--intrinsics fx,fy,cx,cy is required"),  # mvo-run's input resolution (runtime.run_inputs)
])
def test_cli_one_line_errors(textures, tmp_path, args, message):
    make_clip(textures, tmp_path / "frames", n=2)
    result = make_runner().invoke(classical.app, [str(tmp_path / "frames"), "--output", str(tmp_path / "o.txt")] + args)
    assert result.exit_code == 2
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o.txt").exists()


def test_cli_by_index_ground_truth_follows_start_and_stride(textures, tmp_path):
    gt = make_clip(textures, tmp_path / "frames", n=6)
    write_kitti(tmp_path / "gt_kitti.txt", gt)  # no timestamps: one pose per source frame
    k = ",".join(str(v) for v in K_RENDER)
    args = [str(tmp_path / "frames"), "--intrinsics", k, "--input-size", "240x320", "--start", "1", "--stride", "2",
            "--gt", str(tmp_path / "gt_kitti.txt"), "--output", str(tmp_path / "o.txt"),
            "--json", str(tmp_path / "r.json")]
    result = make_runner().invoke(classical.app, args)
    assert result.exit_code == 0, result.output
    evaluation = json.loads((tmp_path / "r.json").read_text())["evaluation"]
    tartan = evaluation["tartanvo_scale"]
    assert tartan["matched"] == 3 and tartan["ate"]["rmse"] < 0.01  # frames 1, 3, 5 against GT poses 1, 3, 5
    gt_used = gt.positions[[1, 3, 5]]
    assert tartan["gt_path_length"] == pytest.approx(np.linalg.norm(np.diff(gt_used, axis=0), axis=1).sum())


def test_cli_missing_input(tmp_path):
    result = make_runner().invoke(classical.app, [str(tmp_path / "nowhere"), "--intrinsics", "300,300,160,120"])
    assert result.exit_code == 2 and "input not found" in result.stderr
    result = make_runner().invoke(classical.app, [str(tmp_path / "nowhere"), "--dataset", "kitti"])
    assert result.exit_code == 2 and "missing" in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_kitti_clip_per_frame_scale_ate(shared_data):
    """Measured (msac, OpenCV 5.1): ATE 0.031 m (Sim(3)), 0.013 m (per-frame GT scale), RPE rot 0.044 deg,
    0 degenerate pairs; the bounds are ~3-4x that."""
    seq = read_dataset(shared_data / "kitti_seq1", "kitti")
    trajectory, motions, stats = classical.run_classical(seq)
    assert len(trajectory) == 51 and motions.shape == (50, 6)
    assert stats.summary()["degenerate"] == 0
    np.testing.assert_allclose(np.linalg.norm(motions[:, :3], axis=1), 1.0)
    assert np.all(motions[:, 0] > 0.95)  # driving forward: NED +x
    tartan = evaluate(trajectory, seq.ground_truth, tartanvo_scale=True)
    assert tartan["ate"]["rmse"] < 0.05
    assert tartan["rpe"]["rot_deg"]["mean"] < 0.15
    assert evaluate(trajectory, seq.ground_truth)["ate"]["rmse"] < 0.1
