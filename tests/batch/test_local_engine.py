"""mvo-batch --engine local, with Ray made unimportable: the issue's three-sequence check in one process,
and the one-line message for --engine ray without Ray."""

from __future__ import annotations

import json
import sys

from mvoformer.runtime.batch.ray_engine import RAY_MISSING

from tests.support.batch_runs import batch_args, broken_then_rerun


def test_three_sequences_one_broken_then_rerun_without_ray(monkeypatch, mvo_batch, batch_list, tmp_path,
                                                           mvo_run_outputs):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    broken_then_rerun(mvo_batch, batch_list, tmp_path / "out", mvo_run_outputs, "--engine", "local")
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["engine"] == {"name": "local", "workers": 1, "threads": 1}


def test_ray_engine_without_ray_is_one_line(monkeypatch, mvo_batch, batch_list, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)
    result = mvo_batch(*batch_args(batch_list, tmp_path / "out"))
    assert result.exit_code == 2
    assert result.stderr == f"error: {RAY_MISSING}\n"
    assert not (tmp_path / "out").exists()  # refused before anything is written
