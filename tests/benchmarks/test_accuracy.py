"""benchmarks/accuracy.py: scores on analytic trajectories, the synthetic test set, n/a with reasons, and
smoke runs of the command on a tiny model (synthetic, and the shared KITTI clip where it exists)."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mvoformer.runtime import geometry as G
from mvoformer.runtime.model_dir import load_model_dir
from mvoformer.runtime.trajectory import Trajectory

from benchmarks import _accuracy_methods as methods
from benchmarks import _accuracy_report as report
from benchmarks import _accuracy_sequences as sequences
from benchmarks import accuracy
from tests.support.tiny_models import tiny_model_dir

SYN_SIZE, SYN_FRAMES = "128x160", 6


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    return tiny_model_dir(tmp_path_factory.mktemp("accuracy-model"), "flow_only", "dis")


def invoke(args: list[str]) -> str:
    result = CliRunner().invoke(accuracy.app, args)
    assert result.exit_code == 0, result.output + repr(result.exception)
    return result.output


def table_rows(markdown: str) -> dict[tuple[str, str], list[str]]:
    """{(row label, method): cells after the label} of the markdown table (header and rule excluded); a
    row's label stands on its first method's line only."""
    lines = [line for line in markdown.splitlines() if line.startswith("| ")][1:]
    rows, label = {}, None
    for cells in ([c.strip() for c in line.strip("|").split("|")] for line in lines):
        label = cells[0] or label
        rows[(label, cells[4])] = cells[1:]
    return rows


def labels(markdown: str) -> list[str]:
    return list(dict.fromkeys(label for label, _ in table_rows(markdown)))


# ------------------------------------------------------------------------------------------ scores


def helix(n: int = 20) -> Trajectory:
    """A camera moving forward on a helix while turning: positions span 3-D, so Sim(3) is well posed."""
    k = np.arange(n, dtype=np.float64)
    rot = G.rotvec_to_matrix(np.stack([0.02 * k, 0.05 * k, np.zeros(n)], axis=1))
    pos = np.stack([np.cos(0.3 * k), 0.2 * k, np.sin(0.3 * k) + 0.5 * k], axis=1)
    return Trajectory(G.se3(rot, pos), k / 10.0, "camera")


def run_of(trajectory: Trajectory, seconds: float = 2.0) -> methods.MethodRun:
    motions = G.matrices_to_motions(G.relative_motions(G.camera_to_ned(trajectory.poses)))
    return methods.MethodRun(trajectory, motions, seconds)


def test_perfect_estimate_scores_zero_and_its_own_motion():
    gt = helix()
    values, errors, _ = methods.score(run_of(gt), gt, 0.01)
    assert errors == {}
    assert values["ate_sim3_m"] < 1e-9 and values["ate_gt_scale_m"] < 1e-9 and values["rpe_rot_deg"] < 1e-6
    steps = G.relative_motions(gt.poses)
    assert values["mean_translation"] == pytest.approx(np.linalg.norm(steps[:, :3, 3], axis=1).mean(), rel=1e-12)
    assert values["mean_rotation_deg"] == pytest.approx(np.degrees(np.hypot(0.02, 0.05)), rel=1e-9)
    assert values["fps"] == pytest.approx(20 / 2.0)


def test_scaled_estimate_is_exact_after_sim3_and_gt_scale():
    gt = helix()
    poses = gt.poses.copy()
    poses[:, :3, 3] *= 0.25  # a monocular estimate: right shape, wrong scale
    values, errors, details = methods.score(run_of(Trajectory(poses, gt.timestamps, "camera")), gt, 0.01)
    assert errors == {}
    assert values["ate_sim3_m"] < 1e-9 and values["ate_gt_scale_m"] < 1e-9
    assert details["sim3"]["scale"] == pytest.approx(4.0, rel=1e-9)
    assert values["mean_translation"] == pytest.approx(0.25 * np.linalg.norm(
        G.relative_motions(gt.poses)[:, :3, 3], axis=1).mean(), rel=1e-12)


def test_static_estimate_gives_reasons_not_numbers_for_ate():
    gt = helix()
    poses = np.repeat(np.eye(4)[None], len(gt), axis=0)
    values, errors, _ = methods.score(run_of(Trajectory(poses, gt.timestamps, "camera")), gt, 0.01)
    assert values["ate_sim3_m"] is None and "degenerate" in errors["ate_sim3_m"]
    assert values["ate_gt_scale_m"] is None and "degenerate" in errors["ate_gt_scale_m"]
    assert values["mean_translation"] == 0.0 and values["mean_rotation_deg"] == 0.0
    # RPE rotation needs no alignment: the estimate misses every GT rotation step.
    assert values["rpe_rot_deg"] == pytest.approx(np.degrees(np.hypot(0.02, 0.05)), rel=1e-6)


# ------------------------------------------------------------------------------------ sequences


def test_synthetic_set_is_disjoint_from_training_and_mixes_kinds():
    seqs = [sequences.render_synthetic(i, 3, (64, 80)) for i in range(4)]
    assert [s.info["seed"] for s in seqs] == [9000, 9001, 9002, 9003]
    assert [s.info["kind"] for s in seqs] == ["driving", "handheld", "aerial", "driving"]
    training = {2026 * 100003 + i for i in range(80)}
    assert not training & {s.info["seed"] for s in seqs}
    s = seqs[0]
    fx, fy, cx, cy = s.intrinsics
    assert s.classical_intrinsics == (fx, fy, cx - 0.5, cy - 0.5)  # OpenCV puts pixel centres at integers
    assert s.frames[0].shape == (64, 80, 3) and s.frames[0].dtype == np.uint8
    assert s.ground_truth.convention == "camera" and np.allclose(s.timestamps, [0.0, 0.1, 0.2])


def test_gt_motion_per_frame():
    gt = helix()
    g = sequences.gt_motion(gt, gt.timestamps, 0.01)
    steps = np.linalg.norm(np.diff(gt.poses[:, :3, 3], axis=0), axis=1)
    assert g["matched"] == 20 and g["path_length_m"] == pytest.approx(steps.sum(), rel=1e-12)
    assert g["mean_translation_m"] == pytest.approx(steps.mean(), rel=1e-12)
    assert g["displacement_m"] == pytest.approx(np.linalg.norm(gt.poses[-1, :3, 3] - gt.poses[0, :3, 3]))


# --------------------------------------------------------------------------------------- report


def fake_record(name: str, group: str, ate: float | None, reason: str = "") -> dict:
    metrics = {m: 1.0 for m in methods.METRICS}
    metrics["ate_sim3_m"] = ate
    classical = {"metrics": metrics, "errors": {} if ate is not None else {"ate_sim3_m": reason}}
    others = {m: {"metrics": {x: 2.0 for x in methods.METRICS}, "errors": {}} for m in methods.METHODS}
    return {"name": name, "group": group, "frames": 5, "gt": {"mean_translation_m": 0.5, "mean_rotation_deg": 1.0},
            "methods": {**others, "classical": classical}}


def test_rows_average_over_computed_sequences_and_footnote_the_rest():
    records = [fake_record("a", "synthetic driving", 0.2), fake_record("b", "synthetic driving", None, "static"),
               fake_record("c", "synthetic aerial", 0.6)]
    rows = report.make_rows(records)
    assert [r.label for r in rows] == ["synthetic driving", "synthetic aerial", "synthetic mean"]
    assert rows[0].values["classical"]["ate_sim3_m"] == pytest.approx(0.2)
    assert rows[2].values["classical"]["ate_sim3_m"] == pytest.approx(0.4)
    assert rows[2].left_out["classical"]["ate_sim3_m"] == ["b: static"]
    md = report.markdown(rows, records, "model dir m")
    cells = table_rows(md)
    ate = 4  # cells after the label: frames, GT m/frame, GT deg/frame, method, ATE Sim(3)
    cv = lambda label: cells[(label, "cv")]  # noqa: E731
    assert cv("synthetic driving")[ate] == "0.2 [1]" and cv("synthetic mean")[ate] == "0.4 [1]"
    assert cv("synthetic aerial")[ate] == "0.6" and cells[("synthetic driving", "net")][0] == "2 × 5"
    assert cells[("synthetic driving", "net+BA")][ate] == "2" and cv("synthetic driving")[0] == ""
    assert [method for label, method in cells if label == "synthetic mean"] == ["net", "net+BA", "cv", "cv+BA"]
    assert "- [1] b: static" in md


# ----------------------------------------------------------------------------------- the command


def test_synthetic_run_writes_every_field(model, tmp_path):
    out, md = tmp_path / "acc.json", tmp_path / "acc.md"
    output = invoke(["--model", str(model), "--skip-shared", "--synthetic-sequences", "1", "--synthetic-frames",
                     str(SYN_FRAMES), "--synthetic-size", SYN_SIZE, "--threads", "1", "--device", "cpu",
                     "--json", str(out), "--markdown", str(md)])
    record = json.loads(out.read_text())
    assert record["versions"]["onnxruntime"] and record["versions"]["mvoformer"]
    for key in ("date", "machine", "commit", "versions", "benchmark", "model", "protocol", "sequences", "rows",
                "markdown", "options", "wall_seconds"):
        assert key in record, key
    spec = load_model_dir(model)
    assert record["model"]["manifest_sha256"] == hashlib.sha256((model / "manifest.json").read_bytes()).hexdigest()
    for graph, entry in record["model"]["graphs"].items():
        assert entry["sha256"] == hashlib.sha256((model / entry["file"]).read_bytes()).hexdigest(), graph
    assert record["model"]["input_size"] == list(spec.input_size)
    (seq,) = record["sequences"]
    assert seq["name"] == "synthetic_driving_9000" and seq["frames"] == SYN_FRAMES
    for method in methods.METHODS:
        result = seq["methods"][method]
        assert set(result["metrics"]) == set(methods.METRICS)
        assert all(math.isfinite(v) for v in result["metrics"].values()), (method, result["errors"])
        assert result["frames"] == SYN_FRAMES and result["errors"] == {}
    assert seq["methods"]["network"]["run"]["providers"] == ["CPUExecutionProvider"]
    # A driving sequence has parallax in every pair: the baseline's unit steps all have length 1.
    assert seq["methods"]["classical"]["metrics"]["mean_translation"] == pytest.approx(1.0)
    rows = table_rows(record["markdown"])
    assert labels(record["markdown"]) == ["synthetic driving", "synthetic mean"]
    for method in ("net", "net+BA", "cv", "cv+BA"):  # the mean over one sequence is that sequence
        assert rows[("synthetic driving", method)][4:] == rows[("synthetic mean", method)][4:]
    assert "backend_stats" in seq["methods"]["network_ba"]["run"] and "backend_stats" not in seq["methods"]["network"]["run"]
    assert md.read_text().strip() == record["markdown"].strip() and record["markdown"] in output
    assert "n/a" not in record["markdown"]


def test_absent_clip_is_a_row_of_na_with_its_reason(model, tmp_path):
    out = tmp_path / "acc.json"
    invoke(["--model", str(model), "--data-root", str(tmp_path / "nowhere"), "--datasets", "kitti_seq1",
            "--synthetic-sequences", "0", "--json", str(out)])
    record = json.loads(out.read_text())
    (seq,) = record["sequences"]
    assert seq["error"] and "missing" in seq["error"]
    for method in ("net", "net+BA", "cv", "cv+BA"):
        cells = table_rows(record["markdown"])[("kitti_seq1", method)]
        assert all(c.startswith("n/a [1]") for c in cells[4:]), cells
    assert f"- [1] kitti_seq1: {seq['error']}" in record["markdown"]


def test_method_that_fails_to_run_is_reported(model):
    seq = sequences.render_synthetic(0, 3, (64, 80))
    bad = sequences.EvalSequence("bad", "bad", seq.frames, seq.timestamps, (50.0, 50.0, 500.0, 30.0),
                                 (50.0, 50.0, 500.0, 30.0), seq.ground_truth)
    result = methods.run_and_score("network", bad, load_model_dir(model), "cpu", 1, 0.01)
    assert all(v is None for v in result["metrics"].values())
    assert "principal point" in result["error"] and result["errors"]["fps"] == result["error"]


def test_missing_default_model_names_the_fix(tmp_path, monkeypatch):
    monkeypatch.setattr(accuracy, "load_model_dir", lambda path: load_model_dir(tmp_path / "absent"))
    result = CliRunner().invoke(accuracy.app, ["--skip-shared", "--json", str(tmp_path / "x.json")])
    assert result.exit_code == 2 and "pass --model DIR" in result.output


def test_kitti_clip(model, shared_data, tmp_path):
    out = tmp_path / "acc.json"
    invoke(["--model", str(model), "--data-root", str(shared_data), "--datasets", "kitti_seq1", "--max-frames", "10",
            "--synthetic-sequences", "0", "--threads", "1", "--device", "cpu", "--json", str(out)])
    record = json.loads(out.read_text())
    (seq,) = record["sequences"]
    assert seq["name"] == "kitti_seq1" and seq["frames"] == 10 and seq["info"]["image_size"] == [370, 1226]
    # KITTI drives ~1.2 m per frame straight ahead at 10 Hz.
    assert 1.0 < seq["gt"]["mean_translation_m"] < 1.4
    for method in methods.METHODS:
        assert all(math.isfinite(v) for v in seq["methods"][method]["metrics"].values()), method
    assert seq["methods"]["classical"]["metrics"]["ate_gt_scale_m"] < 0.1  # the baseline follows the drive (0.012 m)
    assert labels(record["markdown"]) == ["kitti_seq1"]
