"""The batch report: a row per sequence, a failure as one line, the mean, median and worst of each column."""

from __future__ import annotations

import pytest

from mvoformer.runtime.batch.report import batch_report, format_table


def record(name: str, status: str, frames: int = 0, fps: float = 0.0, ate: float | None = None, **extra) -> dict:
    evaluation = None if ate is None else {"ate": {"rmse": ate}, "rpe": {"trans": {"rmse": ate / 10},
                                                                         "rot_deg": {"rmse": ate / 100}}}
    return dict(name=name, status=status, input=f"/v/{name}.mp4", frames=frames, fps=fps, evaluation=evaluation,
                **extra)


RECORDS = [record("a", "done", 80, 20.0, 0.1), record("bad", "failed", error="cannot open video /v/bad.mp4"),
           record("b", "kept", 40, 10.0, 0.4), record("c", "done", 60, 30.0), record("d", "interrupted")]


def test_statistics_cover_the_finished_sequences_that_have_the_figure():
    report = batch_report(RECORDS, engine=None)
    assert report["counts"] == {"done": 2, "kept": 1, "failed": 1, "interrupted": 1, "sequences": 5}
    agg = report["aggregate"]
    assert agg["frames"] == {"mean": 60.0, "median": 60, "worst": 40, "count": 3}  # worst: fewest
    assert agg["fps"]["worst"] == 10.0 and agg["fps"]["median"] == 20.0  # worst: slowest
    assert agg["ate_rmse"] == {"mean": pytest.approx(0.25), "median": pytest.approx(0.25), "worst": 0.4, "count": 2}
    assert report["sequences"][1] == {"name": "bad", "status": "failed", "input": "/v/bad.mp4",
                                      "error": "cannot open video /v/bad.mp4"}
    assert report["sequences"][0]["summary"] == "a/summary.json"


def test_the_table_has_one_line_per_sequence_then_the_statistics():
    lines = format_table(batch_report(RECORDS)).splitlines()
    assert [line.split()[0] for line in lines] == ["sequence", "a", "bad", "b", "c", "d", "mean", "median", "worst"]
    assert lines[2].split(None, 1)[1] == "failed: cannot open video /v/bad.mp4"
    assert lines[4].split()[1:] == ["done", "60", "30.00", "-", "-", "-"]
    assert lines[8].split()[1:] == ["40", "10.00", "0.4000", "0.0400", "0.0040"]
