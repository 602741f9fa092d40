"""The classical baseline's command (benchmarks/classical.py): trajectory file, evaluation, JSON record,
one-line errors, the ground-truth scale mode, and the KITTI clip (its two-view method is tested in
tests/runtime/test_classical_motion.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mvoformer.runtime.datasets import read_dataset
from mvoformer.runtime.evaluation import evaluate
from mvoformer.runtime.motion.classical import MODEL_INPUT_SIZE
from mvoformer.runtime.pose_chain import ScaleMode
from mvoformer.runtime.run.inputs import open_input
from mvoformer.runtime.trajectory import read_trajectory, write_kitti, write_tum

from benchmarks import classical
from tests.support.corridor import INPUT, K_RENDER, angle_deg, corridor_textures, make_clip


@pytest.fixture(scope="module")
def textures() -> list[np.ndarray]:
    return corridor_textures()


def test_cli_writes_a_tum_file_and_evaluates(textures, tmp_path, runner):
    gt = make_clip(textures, tmp_path / "frames")
    write_tum(tmp_path / "gt.txt", gt)
    out = tmp_path / "est.txt"
    k = ",".join(str(v) for v in K_RENDER)
    result = runner.invoke(classical.app, [str(tmp_path / "frames"), "--intrinsics", k, "--fps", "10",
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
    write_tum(tmp_path / "gt.txt", gt)
    src = open_input(str(tmp_path / "frames"), intrinsics=",".join(map(str, K_RENDER)), gt=tmp_path / "gt.txt", fps=10)
    run = classical.run_classical(src, ScaleMode.GT, INPUT)
    trajectory, motions, stats = run.poses.trajectory(), run.poses.motion_array(), run.stats
    gt_steps = np.linalg.norm(np.diff(gt.positions, axis=0), axis=1)
    np.testing.assert_allclose(np.linalg.norm(np.diff(trajectory.positions, axis=0), axis=1), gt_steps, rtol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(motions[:, :3], axis=1), 1.0)  # the raw motions keep unit length
    assert stats.frames == 4 and stats.pairs == 3 and stats.skipped == 0
    assert evaluate(trajectory, gt, align="se3")["ate"]["rmse"] < 0.01  # metric without any scale fit


@pytest.mark.parametrize("args,message", [
    (["--intrinsics", "300,300,160"], "--intrinsics needs 4 comma-separated numbers"),
    (["--intrinsics", "-300,300,160,120"], "focal lengths must be positive"),
    (["--intrinsics", "300,300,160,120", "--scale", "gt"], "scale mode 'gt' needs ground truth"),
    ([], "--intrinsics fx,fy,cx,cy is required"),  # mvo-run's input resolution (runtime.run.inputs)
])
def test_cli_one_line_errors(textures, tmp_path, args, message, runner):
    make_clip(textures, tmp_path / "frames", n=2)
    result = runner.invoke(classical.app, [str(tmp_path / "frames"), "--output", str(tmp_path / "o.txt")] + args)
    assert result.exit_code == 2
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o.txt").exists()


def test_cli_by_index_ground_truth_follows_start_and_stride(textures, tmp_path, runner):
    gt = make_clip(textures, tmp_path / "frames", n=6)
    write_kitti(tmp_path / "gt_kitti.txt", gt)  # no timestamps: one pose per source frame
    k = ",".join(str(v) for v in K_RENDER)
    args = [str(tmp_path / "frames"), "--intrinsics", k, "--input-size", "240x320", "--start", "1", "--stride", "2",
            "--gt", str(tmp_path / "gt_kitti.txt"), "--output", str(tmp_path / "o.txt"),
            "--json", str(tmp_path / "r.json")]
    result = runner.invoke(classical.app, args)
    assert result.exit_code == 0, result.output
    evaluation = json.loads((tmp_path / "r.json").read_text())["evaluation"]
    tartan = evaluation["tartanvo_scale"]
    assert tartan["matched"] == 3 and tartan["ate"]["rmse"] < 0.01  # frames 1, 3, 5 against GT poses 1, 3, 5
    gt_used = gt.positions[[1, 3, 5]]
    assert tartan["gt_path_length"] == pytest.approx(np.linalg.norm(np.diff(gt_used, axis=0), axis=1).sum())


def test_cli_missing_input(tmp_path, runner):
    result = runner.invoke(classical.app, [str(tmp_path / "nowhere"), "--intrinsics", "300,300,160,120"])
    assert result.exit_code == 2 and "input not found" in result.stderr
    result = runner.invoke(classical.app, [str(tmp_path / "nowhere"), "--dataset", "kitti"])
    assert result.exit_code == 2 and "missing" in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_kitti_clip_per_frame_scale_ate(shared_data):
    """Measured (msac, OpenCV 5.1): ATE 0.031 m (Sim(3)), 0.013 m (per-frame GT scale), RPE rot 0.044 deg,
    0 degenerate pairs; the bounds are ~3-4x that."""
    seq = read_dataset(shared_data / "kitti_seq1", "kitti")
    run = classical.run_classical(open_input(str(seq.root), "kitti"), ScaleMode.NETWORK, MODEL_INPUT_SIZE)
    trajectory, motions, stats = run.poses.trajectory(), run.poses.motion_array(), run.stats
    assert len(trajectory) == 51 and motions.shape == (50, 6)
    assert stats.summary()["degenerate"] == 0
    np.testing.assert_allclose(np.linalg.norm(motions[:, :3], axis=1), 1.0)
    assert np.all(motions[:, 0] > 0.95)  # driving forward: NED +x
    tartan = evaluate(trajectory, seq.ground_truth, tartanvo_scale=True)
    assert tartan["ate"]["rmse"] < 0.05
    assert tartan["rpe"]["rot_deg"]["mean"] < 0.15
    assert evaluate(trajectory, seq.ground_truth)["ate"]["rmse"] < 0.1
