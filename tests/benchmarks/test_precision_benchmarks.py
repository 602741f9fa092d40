"""The precision axis of benchmarks/fps.py (_fps_precision) and benchmarks/accuracy_precision.py: option rules,
rows and changes from known records (fast), and smoke runs of both commands on real calibration frames (slow)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from mvoformer.runtime.precision import Precision

from benchmarks import _accuracy_precision as acc
from benchmarks import _fps_precision as fps_precision
from benchmarks import accuracy_precision, fps


def test_precision_option_rules():
    assert fps_precision.parse("int8", "cpu") == (Precision.FP32, Precision.INT8)
    assert fps_precision.parse("int8, fp32,int8", "cpu") == (Precision.FP32, Precision.INT8)
    assert fps_precision.parse("fp32,fp16", "cuda") == (Precision.FP32, Precision.FP16)
    with pytest.raises(ValueError, match="fp16 needs --device cuda or tensorrt"):
        fps_precision.parse("fp16", "cpu")
    with pytest.raises(ValueError, match="each must be one of fp32, fp16, int8"):
        fps_precision.parse("bf16", "cpu")
    assert fps_precision.side(Precision.FP32) == "ort" and fps_precision.side(Precision.INT8) == "ort-int8"


def record(name, group, scores):
    """A sequence record with the same scores under both protocols: {precision: (ate, ate_gt, rot, fps)}."""
    per = {p: dict(zip(acc.SCORES, v)) for p, v in scores.items()}
    return {"name": name, "group": group, "frames": 10, "scores": {k: per for k in acc.PROTOCOLS}, "errors": {}}


def test_accuracy_rows_changes_and_the_five_percent_target():
    records = [record("kitti", "kitti", {"fp32": (1.0, 0.5, 0.2, 40.0), "int8": (1.03, 0.5, 0.21, 38.0)}),
               record("s1", "synthetic driving", {"fp32": (2.0, 1.0, 0.1, 40.0), "int8": (2.2, 0.9, 0.1, 38.0)}),
               record("s2", "synthetic aerial", {"fp32": (4.0, 1.0, None, 40.0), "int8": (4.0, 1.1, None, 38.0)})]
    table = acc.rows(records, "network")
    assert [r["row"] for r in table] == ["kitti", "synthetic driving", "synthetic aerial", "synthetic mean"]
    assert table[0]["change"]["int8"]["ate_sim3_m"] == pytest.approx(0.03)
    assert table[0]["change"]["int8"]["rpe_rot_deg"] == pytest.approx(0.05)
    assert table[3]["means"]["fp32"]["ate_sim3_m"] == pytest.approx(3.0)
    assert table[3]["change"]["int8"]["ate_sim3_m"] == pytest.approx(0.2 / 6.0)
    assert table[2]["change"]["int8"]["rpe_rot_deg"] is None  # not computed: no change either
    target = acc.target(table)
    assert target["max_abs_ate_change"] == pytest.approx(0.1) and target["met"] is False
    md = acc.markdown(table)
    assert "| kitti | 1 / 1.03 (+3.0 %) | 0.5 / 0.5 (+0.0 %) | 0.2 / 0.21 (+5.0 %) | 40.0 / 38.0 |" in md
    assert "n/a / n/a (n/a)" in md


@pytest.mark.slow
def test_accuracy_precision_runs_the_default_model_at_int8(shared_data, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    out = tmp_path / "acc.json"
    result = CliRunner().invoke(accuracy_precision.app, ["--skip-shared", "--synthetic-sequences", "1",
                                                         "--synthetic-frames", "6", "--json", str(out)])
    assert result.exit_code == 0, result.output + repr(result.exception)
    rec = json.loads(out.read_text())
    assert set(rec["models"]) == {"fp32", "int8"} and rec["int8"] == "every graph"
    assert rec["models"]["int8"]["graphs"]["decoder"]["precision"]["numerics"] == "int8"
    assert set(rec["rows"]) == set(acc.PROTOCOLS) and rec["target"]["target"] == acc.TARGET_ATE_CHANGE
    assert all(r["means"]["int8"]["ate_sim3_m"] > 0 for t in rec["rows"].values() for r in t)
    assert "cpu_flags" in rec["machine"] and "The network alone" in result.output


@pytest.mark.slow
def test_fps_measures_int8_beside_fp32_in_the_same_blocks(shared_data, tmp_path):
    out = tmp_path / "fps.json"
    result = CliRunner().invoke(fps.app, ["--tiny", "--pairs", "2", "--warmup", "1", "--block", "1", "--frames",
                                          "synthetic", "--precision", "fp32,int8", "--int8-all", "--no-probes", "--no-backend-cost",
                                          "--json", str(out), "--cache-dir", str(tmp_path / "cache")])
    assert result.exit_code == 0, result.output + repr(result.exception)
    rec = json.loads(out.read_text())
    assert rec["design"]["order"] == [["ort", "ort-int8", "torch"], ["torch", "ort-int8", "ort"]]
    int8 = rec["precisions"]["int8"]
    assert {g["numerics"] for g in int8["model"]["graphs"].values()} == {"int8"}
    assert int8["ort"]["end_to_end"]["n"] == 2 and int8["speedup_vs_ort_fp32"] > 0
    assert int8["motion_vs_ort_fp32"]["pairs"] == 3 and int8["motion_vs_ort_fp32"]["rel"] > 0
    assert "| int8 | flow_features, flow, dino, decoder |" in rec["markdown"]
    assert set(rec["precision_profiles"]["int8"]) == {"flow_features", "flow", "dino", "decoder"}


def test_the_calibration_clip_is_not_scored(tmp_path, capsys):
    reduced, fp32 = tmp_path / "int8", tmp_path / "fp32"
    for folder, manifest in ((reduced, {"reduction": {"calibration": {"folder": "/data/rgbd_dataset_freiburg1_rpy_150"}}}),
                             (fp32, {"graphs": {}})):
        folder.mkdir()
        (folder / "manifest.json").write_text(json.dumps(manifest))
    calibrated_on = accuracy_precision.calibration_folders({"fp32": fp32, "int8": reduced})
    assert calibrated_on == {"rgbd_dataset_freiburg1_rpy_150"}
    names = [s.name for s in accuracy_precision.sequences(tmp_path / "nowhere", False, None, 0, 4, (48, 64), 0,
                                                          calibrated_on)]
    assert names == []
    err = capsys.readouterr().err
    assert "rgbd_dataset_freiburg1_rpy_150: not evaluated: the reduced models were calibrated on its frames" in err
    assert "kitti_seq1: not evaluated" in err  # absent here, with its own reason
