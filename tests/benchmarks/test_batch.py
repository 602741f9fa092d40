"""benchmarks/batch.py: the workload (each copy its own sequence) and, in the slow suite, a smoke run of the
three modes (no timed assertion: the record's fields and the batch's files equal to mvo-run's)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from benchmarks import batch


def test_the_workload_is_copies_of_the_sample_and_the_kitti_clip(tmp_path, shared_data):
    entries = batch.workload(tmp_path, 2)
    assert [e.name for e in entries] == ["sample_0", "sample_1", "kitti_0", "kitti_1"]
    assert all(e.input.is_symlink() and e.input.parent == tmp_path for e in entries)
    assert entries[2].intrinsics == "707.0912,707.0912,601.8873,183.1104"  # P2 of calib.txt


@pytest.mark.slow
def test_smoke_run(tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "batch.json"
    result = CliRunner().invoke(batch.app, ["--copies", "1", "--max-frames", "5", "--json", str(out)])
    assert result.exit_code == 0, result.output
    record = json.loads(out.read_text())
    assert record["frames"] == 5 * len(record["sequences"])
    assert list(record["modes"]) == ["sequential mvo-run", "mvo-batch, 1 worker", "mvo-batch, 2 workers"]
    for label in ("mvo-batch, 1 worker", "mvo-batch, 2 workers"):
        mode = record["modes"][label]
        assert mode["startup_seconds"] > 0 and mode["identical_to_mvo_run"] == dict.fromkeys(batch.FILES, True)
    assert record["modes"]["sequential mvo-run"]["ratio_vs_sequential"] == 1.0
