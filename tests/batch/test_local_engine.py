"""mvo-batch --engine local, with Ray made unimportable: the issue's three-sequence check in one process,
and the one-line message for --engine ray without Ray."""

from __future__ import annotations

import json
import sys

from mvoformer.runtime.batch.ray_engine import RAY_MISSING

from tests.support.batch_runs import SAMPLE, batch_args, broken_then_rerun


def test_three_sequences_one_broken_then_rerun_without_ray(monkeypatch, runner, mvo_batch, batch_list, tmp_path,
                                                           mvo_run_outputs):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    out = tmp_path / "out"
    broken_then_rerun(mvo_batch, batch_list, out, mvo_run_outputs, "--engine", "local")
    report = json.loads((out / "report.json").read_text())
    assert report["engine"] == {"name": "local", "workers": 1, "threads": 1}

    # The summary's evaluation is mvo-eval's on the same files, and the report's row takes its figures.
    from mvoformer.cli.eval import app

    evaluated = runner.invoke(app, [str(SAMPLE / "groundtruth_tum.txt"), str(out / "a" / "trajectory.txt"),
                                    "--json", str(tmp_path / "eval.json")])  # REF EST, evo's order
    assert evaluated.exit_code == 0, evaluated.stderr
    expected = json.loads((tmp_path / "eval.json").read_text())
    summary = json.loads((out / "a" / "summary.json").read_text())
    assert summary["evaluation"] == {k: v for k, v in expected.items() if k not in ("per_frame", "est_file",
                                                                                       "gt_file", "ref_file")}
    row = next(s for s in report["sequences"] if s["name"] == "a")
    assert (row["ate_rmse"], row["rpe_rot_rmse"]) == (expected["ate"]["rmse"], expected["rpe"]["rot_deg"]["rmse"])


def test_ray_engine_without_ray_is_one_line(monkeypatch, mvo_batch, batch_list, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)
    result = mvo_batch(*batch_args(batch_list, tmp_path / "out"))
    assert result.exit_code == 2
    assert result.stderr == f"error: {RAY_MISSING}\n"
    assert not (tmp_path / "out").exists()  # refused before anything is written
