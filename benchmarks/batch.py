"""Throughput of mvo-batch on the local Ray, with 1 and 2 workers, against one mvo-run call per sequence, on
the same sequences in one run (issue 14's target: 2 workers on 2 cores >= 1.3x the sequential loop).

The workload: ``--copies`` copies (symlinks, so each is its own sequence) of the bundled sample clip (80
frames, 320x240, with its ground truth) and of the shared KITTI clip's frames (51 frames, 1241x376, with
its poses) where ../shared/data exists, in one list file. Each mode is one command, timed from outside as a
user would see it (process start, imports, model sessions, Ray's start-up): ``mvo-run`` once per sequence
with its default threads, then ``mvo-batch`` with ``--workers 1`` (2 threads) and ``--workers 2`` (1 thread
each). Ray's start-up comes from the batch's report and is given apart; frames/s is the sequences' frames
over the wall time, with and without it. Every mode writes the same files; the record says whether the
batch's trajectories equal mvo-run's byte for byte. With ``--rounds 2`` the second round runs the modes in
reverse order, so that load that comes and goes on a shared machine hits each mode alike.

    python -m benchmarks.batch                                  # 4 + 4 sequences, ~3 min on 2 cores
    python -m benchmarks.batch --copies 1 --max-frames 5 --json /tmp/batch.json    # a smoke run
"""

from __future__ import annotations

import datetime as dt
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import typer

from mvoformer.runtime.datasets.kitti import read_calib
from mvoformer.runtime.errors import InputError, one_line_errors

from benchmarks._common import ROOT, SAMPLE, SHARED_DATA, provenance
from benchmarks._fps_report import load_average

RESULTS = ROOT / "benchmarks" / "results"
KITTI = SHARED_DATA / "kitti_seq1"
TARGET_RATIO = 1.3  # issue 14: 2 workers on the 2-core machine vs the sequential mvo-run loop
FILES = ("trajectory.txt", "motions.txt", "plot.png")
SHARED_NOTE = ("measured on a shared machine (other agents' jobs on the same cores: see load_average); the "
               "modes run one after the other, so a change of load between them shows in the ratios")


@dataclass(frozen=True)
class Entry:
    name: str
    input: Path
    intrinsics: str
    gt: Path


def workload(folder: Path, copies: int) -> list[Entry]:
    """The sequences, as symlinks in ``folder``: the sample clip and the KITTI frames, ``copies`` of each."""
    entries = []
    for i in range(copies):
        link = folder / f"sample_{i}.mp4"
        link.symlink_to(SAMPLE / "clip.mp4")
        entries.append(Entry(link.stem, link, str(SAMPLE / "intrinsics.txt"), SAMPLE / "groundtruth_tum.txt"))
    if KITTI.is_dir():
        k = ",".join(f"{v:.10g}" for v in read_calib(KITTI / "calib.txt", 2))
        for i in range(copies):
            link = folder / f"kitti_{i}"
            link.symlink_to(KITTI / "image_2", target_is_directory=True)
            entries.append(Entry(link.name, link, k, KITTI / "poses.txt"))
    return entries


def _timed(command: list[str]) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} exited {done.returncode}: {done.stderr.strip()[-2000:]}")
    return seconds


def sequential(entries: list[Entry], out: Path, extra: list[str]) -> dict:
    """One mvo-run process per sequence, its files named as in a batch's folder."""
    seconds = []
    for e in entries:
        (out / e.name).mkdir(parents=True)
        f = {name: str(out / e.name / name) for name in FILES}
        seconds.append(_timed([sys.executable, "-m", "mvoformer.cli.run", str(e.input), "--intrinsics", e.intrinsics,
                               "--gt", str(e.gt), "-o", f["trajectory.txt"], "--motions", f["motions.txt"],
                               "--plot", f["plot.png"], *extra]))
    return {"wall_seconds": sum(seconds), "per_sequence_seconds": seconds, "startup_seconds": 0.0}


def batch(listing: Path, out: Path, workers: int, extra: list[str]) -> dict:
    """One mvo-batch process on the local Ray that it starts and stops."""
    wall = _timed([sys.executable, "-m", "mvoformer.cli.batch", str(listing), "--out", str(out),
                   "--workers", str(workers), *extra])
    report = json.loads((out / "report.json").read_text())
    if report["counts"]["done"] != report["counts"]["sequences"]:
        raise RuntimeError(f"mvo-batch --workers {workers}: {report['counts']}")
    return {"wall_seconds": wall, "startup_seconds": report["engine"]["startup_seconds"],
            "run_seconds": report["run_seconds"], "engine": report["engine"], "frames": report["frames_run"]}


def frames_of(out: Path, entries: list[Entry]) -> int:
    """Poses written (TUM lines), over all sequences."""
    return sum(sum(1 for line in (out / e.name / "trajectory.txt").read_text().splitlines()
                   if line and not line.startswith("#")) for e in entries)


def same_files(a: Path, b: Path, entries: list[Entry]) -> dict[str, bool]:
    """Per file kind: every sequence's file byte-equal in both output folders."""
    return {name: all((a / e.name / name).read_bytes() == (b / e.name / name).read_bytes() for e in entries)
            for name in FILES}


def run_benchmark(copies: int, rounds: int, max_frames: int | None = None) -> dict:
    extra = [] if max_frames is None else ["--max-frames", str(max_frames)]
    with tempfile.TemporaryDirectory(prefix="mvo-batch-bench-") as tmp:
        tmp = Path(tmp)
        entries = workload(tmp, copies)
        listing = tmp / "list.txt"
        listing.write_text("".join(f"{e.input} {e.intrinsics} {e.gt}\n" for e in entries))
        modes = {"sequential mvo-run": lambda out: sequential(entries, out, extra),
                 "mvo-batch, 1 worker": lambda out: batch(listing, out, 1, extra),
                 "mvo-batch, 2 workers": lambda out: batch(listing, out, 2, extra)}
        runs: dict[str, list[dict]] = {label: [] for label in modes}
        for r in range(rounds):
            for label in (list(modes) if r % 2 == 0 else list(reversed(modes))):
                out = tmp / f"out_{r}_{len(runs[label])}_{label.split()[-1]}"
                log(f"round {r + 1}: {label} ...")
                before = load_average()
                result = modes[label](out)
                result.update(load_average_before=before, load_average_after=load_average(), out=out)
                runs[label].append(result)
        reference = runs["sequential mvo-run"][0]["out"]
        frames = frames_of(reference, entries)
        summary = {label: _summary(results, frames, reference, entries) for label, results in runs.items()}
    base = summary["sequential mvo-run"]["frames_per_second"]
    for s in summary.values():
        s["ratio_vs_sequential"] = s["frames_per_second"] / base
        s["ratio_vs_sequential_after_startup"] = s["frames_per_second_after_startup"] / base
    two = summary["mvo-batch, 2 workers"]
    return dict(provenance(), benchmark="batch", copies=copies, rounds=rounds, max_frames=max_frames, frames=frames,
                sequences=[{"name": e.name, "input": str(e.input.resolve())} for e in entries],
                cores=len(os.sched_getaffinity(0)), modes=summary, target_ratio=TARGET_RATIO,
                target_met=two["ratio_vs_sequential"] >= TARGET_RATIO,
                target_met_after_startup=two["ratio_vs_sequential_after_startup"] >= TARGET_RATIO,
                note=SHARED_NOTE)


def _summary(results: list[dict], frames: int, reference: Path, entries: list[Entry]) -> dict:
    """A mode's median wall time over its rounds, and what it gives."""
    wall = statistics.median(r["wall_seconds"] for r in results)
    startup = statistics.median(r["startup_seconds"] for r in results)
    return {"wall_seconds": wall, "startup_seconds": startup, "frames_per_second": frames / wall,
            "frames_per_second_after_startup": frames / (wall - startup),
            "identical_to_mvo_run": None if results[0]["out"] == reference else same_files(results[0]["out"], reference,
                                                                                           entries),
            "runs": [{k: (str(v) if isinstance(v, Path) else v) for k, v in r.items()} for r in results]}


def table(record: dict) -> str:
    lines = ["| mode | wall s | Ray start-up s | frames/s | frames/s after start-up | vs sequential (after start-up) |",
             "|---|---:|---:|---:|---:|---:|"]
    for label, s in record["modes"].items():
        lines.append(f"| {label} | {s['wall_seconds']:.1f} | {s['startup_seconds']:.1f} | "
                     f"{s['frames_per_second']:.2f} | {s['frames_per_second_after_startup']:.2f} | "
                     f"{s['ratio_vs_sequential']:.2f}x ({s['ratio_vs_sequential_after_startup']:.2f}x) |")
    return "\n".join(lines)


def log(message: str) -> None:
    sys.stderr.write(f"{message}\n")
    sys.stderr.flush()


app = typer.Typer(add_completion=False, pretty_exceptions_show_locals=False, help=__doc__.split("\n\n")[0])


@app.command()
@one_line_errors
def main_command(
    copies: int = typer.Option(4, "--copies", help="Copies of each clip (the sample; KITTI where present)."),
    rounds: int = typer.Option(1, "--rounds", help="Rounds of the three modes (even rounds reversed)."),
    max_frames: Optional[int] = typer.Option(None, "--max-frames", help="Frames per sequence (default: all)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Record path (default: "
                                            "benchmarks/results/batch_<date>.json)."),
) -> None:
    if copies < 1 or rounds < 1:
        raise InputError("--copies and --rounds must be at least 1")
    record = run_benchmark(copies, rounds, max_frames)
    out = json_out or RESULTS / f"batch_{dt.date.today().isoformat()}.json"
    out.write_text(json.dumps(record, indent=2) + "\n")
    typer.echo(table(record))
    typer.echo(f"{record['frames']} frames in {len(record['sequences'])} sequences, {record['cores']} cores; "
               f"target {TARGET_RATIO}x with 2 workers: {'met' if record['target_met'] else 'not met'} "
               f"({'met' if record['target_met_after_startup'] else 'not met'} after Ray's start-up); {out}")


if __name__ == "__main__":
    app()
