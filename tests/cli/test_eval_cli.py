"""mvo-eval REF EST (evo's order): the table, --json and --plot outputs, and one-line errors with exit code 2."""

from __future__ import annotations

import importlib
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
    result = runner.invoke(app, [str(files / "gt.txt"), str(files / "est.txt"), "--json", str(out_json),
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
    args = [str(files / "gt.txt"), str(files / "est.txt"), "--json", str(files / "r.json")]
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
    result = runner.invoke(app, [str(tmp_path / "gt.txt"), str(tmp_path / "est.txt"), "--format-ref", "kitti"])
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
    result = runner.invoke(app, [str(root), str(tmp_path / "est.txt"), "--align", "none",
                                        "--json", str(tmp_path / "r.json")])
    assert result.exit_code == 0, result.output
    record = json.loads((tmp_path / "r.json").read_text())
    assert record["matched"] == 30 and record["convention"] == "ned"
    assert record["ate"]["max"] < 1e-8 and record["rpe"]["trans"]["max"] < 1e-8
    (root / "pose_left.txt").unlink()
    assert_one_line_error(runner.invoke(app, [str(root), str(tmp_path / "est.txt")]), "has no ground truth")


def assert_one_line_error(result, *fragments):
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert "Traceback" not in result.output
    for fragment in fragments:
        assert fragment in lines[0]


def test_bad_inputs_are_one_line_errors(files, runner):
    est, gt = str(files / "est.txt"), str(files / "gt.txt")
    assert_one_line_error(runner.invoke(app, [gt, str(files / "none.txt")]), "none.txt: file not found")
    assert_one_line_error(runner.invoke(app, [gt, est, "--format-gt", "kitti"]),
                          "gt.txt:2: KITTI needs 12 numbers per line, got 8")
    (files / "short.txt").write_text("1 2 3\n")
    assert_one_line_error(runner.invoke(app, [gt, str(files / "short.txt")]), "cannot tell the format from 3 columns")
    write_tum(files / "late.txt", circle(50, stamps_offset=1000.0))
    assert_one_line_error(runner.invoke(app, [gt, str(files / "late.txt")]), "no common timestamps",
                          "[1100.000000, 1104.900000] s", "[100.000000, 119.900000] s")
    write_tum(files / "one.txt", Trajectory(circle(1).poses, [100.0]))
    assert_one_line_error(runner.invoke(app, [gt, str(files / "one.txt")]), "has 1 pose")
    assert_one_line_error(runner.invoke(app, [gt, est, "--delta", "1.5"]), "positive integer")


def test_reproduces_evo_on_kitti_00(shared_data, runner):
    d = shared_data / "evo"
    result = runner.invoke(app, [str(d / "KITTI_00_gt.txt"), str(d / "KITTI_00_ORB.txt"), "--align", "se3",
                                        "--delta", "100", "--delta-unit", "m"])
    assert result.exit_code == 0, result.output
    ate = next(line for line in result.stdout.splitlines() if line.startswith("ATE (m)")).split()
    rpe = next(line for line in result.stdout.splitlines() if line.startswith("RPE trans (m)")).split()
    assert (ate[2], ate[3], ate[7]) == ("1.303450", "1.156997", "3.587949")  # rmse, mean, max
    assert rpe[3] == "1.193976"


def test_the_reference_comes_first_as_in_evo(files, runner):
    """evo_ape tum REF EST: the table names each file in its role, and a swapped pair is another evaluation."""
    gt, est = str(files / "gt.txt"), str(files / "est.txt")
    result = runner.invoke(app, [gt, est, "--json", str(files / "r.json")])
    assert result.exit_code == 0, result.output
    assert f"estimate:      {est} (200 poses)" in result.stdout and f"ground truth:  {gt} (200 poses" in result.stdout
    record = json.loads((files / "r.json").read_text())
    assert (record["gt_file"], record["est_file"]) == (gt, est)
    assert record["alignment"]["scale"] == pytest.approx(2.0, rel=0.01)  # the half-size estimate scaled onto REF


def test_default_rpe_is_evo_rpe_without_alignment(files, runner):
    """The estimate is half the size of the truth: unaligned (evo_rpe) its steps are half as long, so the RPE
    translation is half the truth's step (~0.09 m); aligned (evo_rpe -as) only the noise is left."""
    args = [str(files / "gt.txt"), str(files / "est.txt"), "--json", str(files / "r.json")]
    assert runner.invoke(app, args).exit_code == 0
    plain = json.loads((files / "r.json").read_text())["rpe"]
    assert runner.invoke(app, args + ["--rpe-aligned"]).exit_code == 0
    aligned = json.loads((files / "r.json").read_text())["rpe"]
    assert not plain["aligned"] and aligned["aligned"]
    half_step = 0.5 * np.linalg.norm(np.diff(circle(200).positions, axis=0), axis=1).mean()
    assert plain["trans"]["mean"] == pytest.approx(half_step, rel=0.15) and aligned["trans"]["mean"] < 0.6 * plain["trans"]["mean"]
    assert plain["rot_deg"] == pytest.approx(aligned["rot_deg"])  # a similarity leaves relative rotations alone
    result = runner.invoke(app, args[:2])
    assert "RPE pairs:     199 (delta 1 frames, unaligned, as evo_rpe)" in result.stdout


def test_outputs_are_checked_before_any_work(files, runner, monkeypatch):
    """--plot and --json: folder, type, writability and no collision with REF or EST, before computing."""
    evaluate = importlib.import_module("mvoformer.runtime.evaluation.evaluate")  # the package's name is a function

    def no_work(*args, **kwargs):
        raise AssertionError("computed before the outputs were checked")

    monkeypatch.setattr(evaluate, "compare", no_work)
    gt, est = str(files / "gt.txt"), str(files / "est.txt")
    before = {p.name: p.read_bytes() for p in files.iterdir()}
    cases = [
        (["--plot", str(files / "no" / "p.png")], "--plot", "the folder", "does not exist"),
        (["--plot", str(files / "p.xyz")], "OpenCV cannot write this image type"),
        (["--json", str(files / "no" / "r.json")], "--json", "does not exist"),
        (["--json", str(files)], "is a folder"),
        (["--json", gt], "--json", "is the REF file"),
        (["--json", est], "is the EST file"),
        (["--json", str(files / "r.png"), "--plot", str(files / "r.png")], "--plot and --json are the same file"),
    ]
    for extra, *fragments in cases:
        assert_one_line_error(runner.invoke(app, [gt, est, *extra]), *fragments)
    assert {p.name: p.read_bytes() for p in files.iterdir()} == before


def table_row(stdout, label):
    return next(line for line in stdout.splitlines() if line.startswith(label)).split()


def test_the_readme_figures_are_what_the_default_prints(shared_data, runner):
    """README: fr1_xyz rgbdslam ATE 0.013389 (785 of 788 matched) and RPE 0.005764 (1 frame); KITTI_00 ORB
    Sim(3) 0.937709 and RPE 1.193976 (100 m): each from `mvo-eval REF EST` with no option but --delta."""
    d = shared_data / "evo"
    result = runner.invoke(app, [str(d / "freiburg1_xyz-groundtruth.txt"), str(d / "freiburg1_xyz-rgbdslam.txt")])
    assert result.exit_code == 0, result.output
    assert "matched:       785 pose pairs" in result.stdout and "(788 poses)" in result.stdout
    assert table_row(result.stdout, "ATE (m)")[2] == "0.013389"
    assert table_row(result.stdout, "RPE trans (m)")[3] == "0.005764"
    result = runner.invoke(app, [str(d / "KITTI_00_gt.txt"), str(d / "KITTI_00_ORB.txt"), "--delta", "100",
                                 "--delta-unit", "m"])
    assert result.exit_code == 0, result.output
    assert table_row(result.stdout, "ATE (m)")[2] == "0.937709"
    assert table_row(result.stdout, "RPE trans (m)")[3] == "1.193976"
