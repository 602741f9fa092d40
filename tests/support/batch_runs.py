"""The batch scenario that tests/batch runs on each engine: three sequences, one broken, then a rerun."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "benchmarks" / "sample"
FRAMES = 8  # per sequence: enough for the back end to adjust a window, little enough for a 2-core machine
GOOD, BROKEN = ("a", "b"), "broken"
SEQUENCE_FILES = ["motions.txt", "plot.png", "summary.json", "trajectory.txt"]
SAME_AS_MVO_RUN = ["trajectory.txt", "motions.txt", "plot.png"]


def batch_args(batch_list: Path, out: Path, *extra) -> list[str]:
    return [str(batch_list), "--out", str(out), "--max-frames", str(FRAMES), "--threads", "1", *extra]


def statuses(out: Path) -> dict[str, str]:
    """name -> status in report.json, in the report's order."""
    return {s["name"]: s["status"] for s in json.loads((out / "report.json").read_text())["sequences"]}


def broken_then_rerun(mvo_batch, batch_list: Path, out: Path, mvo_run_outputs: Path, *engine) -> None:
    """The issue's check on one engine (``engine``: its mvo-batch arguments)."""
    first = mvo_batch(*batch_args(batch_list, out, *engine))
    assert first.exit_code == 1, first.stderr  # the batch ran; a sequence failed
    assert list(statuses(out).items()) == [("a", "done"), (BROKEN, "failed"), ("b", "done")]
    for name in GOOD:
        assert sorted(p.name for p in (out / name).iterdir()) == SEQUENCE_FILES
    assert sorted(p.name for p in out.iterdir()) == ["a", "b", "report.json"]  # no folder, no leftover
    errors = [line for line in first.stdout.splitlines() if line.startswith(BROKEN)]
    assert len(errors) == 1 and "failed: cannot open video" in errors[0] and str(batch_list.parent) in errors[0]
    for name in SAME_AS_MVO_RUN:
        assert (out / "a" / name).read_bytes() == (mvo_run_outputs / name).read_bytes(), name
    assert (out / "a" / "trajectory.txt").read_bytes() == (out / "b" / "trajectory.txt").read_bytes().replace(
        b"/b.mp4", b"/a.mp4")  # the same clip under another name: the same poses

    stamps = {name: (out / name / "summary.json").stat().st_mtime_ns for name in GOOD}
    shutil.copy(SAMPLE / "clip.mp4", batch_list.parent / f"{BROKEN}.mp4")  # repaired: the rerun must retry it
    second = mvo_batch(*batch_args(batch_list, out, *engine))
    assert second.exit_code == 0, second.stderr
    assert list(statuses(out).items()) == [("a", "kept"), (BROKEN, "done"), ("b", "kept")]
    assert {name: (out / name / "summary.json").stat().st_mtime_ns for name in GOOD} == stamps
    assert sorted(p.name for p in (out / BROKEN).iterdir()) == SEQUENCE_FILES
