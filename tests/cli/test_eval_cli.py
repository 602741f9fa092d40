"""mvo-eval: the table, --json and --plot outputs, and one-line errors with exit code 2."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from mvoformer.cli.eval import app
from mvoformer.runtime import geometry as G
from mvoformer.runtime.trajectory import Trajectory, write_kitti, write_tum


def circle(n: int, stamps_offset: float = 0.0) -> Trajectory:
    t = np.linspace(0, 2 * np.pi, n)
    pos = np.stack([5 * np.cos(t), np.sin(3 * t), 5 * np.sin(t)], axis=1)
    rot = G.rotvec_to_matrix(np.stack([np.zeros(n), t, np.zeros(n)], axis=1))
    return Trajectory(G.se3(rot, pos), 100.0 + stamps_offset + 0.1 * np.arange(n), "camera")


@pytest.fixture
def files(tmp_path):
    gt = circle(200)
    est_poses = gt.poses.copy()
    est_poses[:, :3, 3] = 0.5 * est_poses[:, :3, 3] + np.random.default_rng(0).normal(scale=0.01, size=(200, 3))
    write_tum(tmp_path / "gt.txt", gt)
    write_tum(tmp_path / "est.txt", gt.with_poses(est_poses), header=["test estimate"])
    return tmp_path


def test_table_json_and_plot(files, runner):
    out_json, out_png = files / "r.json", files / "p.png"
    result = runner.invoke(app, [str(files / "est.txt"), str(files / "gt.txt"), "--json", str(out_json),
                                        "--plot", str(out_png)])
    assert result.exit_code == 0, result.output
    assert "matched:       200 pose pairs (by timestamp, max diff 0.01 s)" in result.stdout
    assert "alignment:     sim3, scale " in result.stdout and "ATE (m)" in result.stdout
    record = json.loads(out_json.read_text())
    assert record["matched"] == 200 and record["alignment"]["scale"] == pytest.approx(2.0, rel=0.01)
    assert len(record["per_frame"]["ate"]) == 200
    # noise of 0.01 m on the half-size estimate is 0.02 m after scaling by 2: rmse ~ 0.02 sqrt(3)
    assert record["ate"]["rmse"] == pytest.approx(0.02 * np.sqrt(3), rel=0.15)
    img = cv2.imread(str(out_png))
    assert img is not None and img.shape[2] == 3


def test_options_change_the_evaluation(files, runner):
    args = [str(files / "est.txt"), str(files / "gt.txt"), "--json", str(files / "r.json")]
    result = runner.invoke(app, args + ["--align", "se3", "--delta", "5", "--delta-unit", "frames"])
    assert result.exit_code == 0, result.output
    se3 = json.loads((files / "r.json").read_text())
    assert se3["alignment"]["method"] == "se3" and se3["ate"]["rmse"] > 1.0 and se3["rpe"]["pairs"] == 39
    result = runner.invoke(app, args + ["--tartanvo-scale", "--delta", "2", "--delta-unit", "m"])
    assert result.exit_code == 0, result.output
    scaled = json.loads((files / "r.json").read_text())
    assert scaled["tartanvo_scale"] and scaled["rpe"]["delta_unit"] == "m"
    result = runner.invoke(app, args + ["--t-max-diff", "0.0"])  # stamps equal: still all matched
    assert result.exit_code == 0, result.output
    exact = json.loads((files / "r.json").read_text())  # this run's file, not the one above
    assert exact["t_max_diff"] == 0.0 and exact["matched"] == 200


def test_kitti_by_index(tmp_path, runner):
    gt = circle(60)
    write_kitti(tmp_path / "gt.txt", gt)
    write_kitti(tmp_path / "est.txt", gt)
    result = runner.invoke(app, [str(tmp_path / "est.txt"), str(tmp_path / "gt.txt"), "--format-gt", "kitti"])
    assert result.exit_code == 0 and "(by index)" in result.stdout


def test_dataset_folder_as_ground_truth(tmp_path, runner):
    """A TartanAir folder (NED poses, index stamps) against a camera-convention TUM estimate stamped by index."""
    root = tmp_path / "P001"
    (root / "image_left").mkdir(parents=True)
    for i in range(30):
        cv2.imwrite(str(root / "image_left" / f"{i:06d}_left.png"), np.zeros((4, 4), np.uint8))
    gt_cam = circle(30)
    rows = G.poses_to_tum(G.camera_to_ned(gt_cam.poses))
    (root / "pose_left.txt").write_text("".join(" ".join(f"{v:.12f}" for v in r) + "\n" for r in rows))
    write_tum(tmp_path / "est.txt", Trajectory(gt_cam.poses, np.arange(30.0), "camera"))
    result = runner.invoke(app, [str(tmp_path / "est.txt"), str(root), "--align", "none",
                                        "--json", str(tmp_path / "r.json")])
    assert result.exit_code == 0, result.output
    record = json.loads((tmp_path / "r.json").read_text())
    assert record["matched"] == 30 and record["convention"] == "ned"
    assert record["ate"]["max"] < 1e-8 and record["rpe"]["trans"]["max"] < 1e-8
    (root / "pose_left.txt").unlink()
    assert_one_line_error(runner.invoke(app, [str(tmp_path / "est.txt"), str(root)]), "has no ground truth")


def assert_one_line_error(result, *fragments):
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert "Traceback" not in result.output
    for fragment in fragments:
        assert fragment in lines[0]


def test_bad_inputs_are_one_line_errors(files, runner):
    est, gt = str(files / "est.txt"), str(files / "gt.txt")
    assert_one_line_error(runner.invoke(app, [str(files / "none.txt"), gt]), "none.txt: file not found")
    assert_one_line_error(runner.invoke(app, [est, gt, "--format-gt", "kitti"]),
                          "gt.txt:2: KITTI needs 12 numbers per line, got 8")
    (files / "short.txt").write_text("1 2 3\n")
    assert_one_line_error(runner.invoke(app, [str(files / "short.txt"), gt]), "cannot tell the format from 3 columns")
    write_tum(files / "late.txt", circle(50, stamps_offset=1000.0))
    assert_one_line_error(runner.invoke(app, [str(files / "late.txt"), gt]), "no common timestamps",
                          "[1100.000000, 1104.900000] s", "[100.000000, 119.900000] s")
    write_tum(files / "one.txt", Trajectory(circle(1).poses, [100.0]))
    assert_one_line_error(runner.invoke(app, [str(files / "one.txt"), gt]), "has 1 pose")
    assert_one_line_error(runner.invoke(app, [est, gt, "--delta", "1.5"]), "positive integer")
    assert_one_line_error(runner.invoke(app, [est, gt, "--plot", str(files / "no" / "p.png")]),
                          "could not write the plot")
    assert_one_line_error(runner.invoke(app, [est, gt, "--json", str(files / "no" / "r.json")]), "No such file")


def test_reproduces_evo_on_kitti_00(shared_data, runner):
    d = shared_data / "evo"
    result = runner.invoke(app, [str(d / "KITTI_00_ORB.txt"), str(d / "KITTI_00_gt.txt"), "--align", "se3",
                                        "--delta", "100", "--delta-unit", "m"])
    assert result.exit_code == 0, result.output
    ate = next(line for line in result.stdout.splitlines() if line.startswith("ATE (m)")).split()
    rpe = next(line for line in result.stdout.splitlines() if line.startswith("RPE trans (m)")).split()
    assert (ate[2], ate[3], ate[7]) == ("1.303450", "1.156997", "3.587949")  # rmse, mean, max
    assert rpe[3] == "1.193976"
