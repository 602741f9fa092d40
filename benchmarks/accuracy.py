"""Accuracy of the default model beside the classical OpenCV baseline: the README's accuracy table.

Sequences: ../shared/data/kitti_seq1 (KITTI), ../shared/data/euroc_v101_micro (EuRoC, ground truth of the
IMU body moved to the camera by T_BS; the drone nearly stands still) and a synthetic test set rendered by
``mvoformer.models.synthetic`` with seeds disjoint from training (``_accuracy_sequences``). On each, the
network (``--scale network``) and the classical baseline run on the same decoded frames; per method: ATE
after Sim(3) alignment, ATE with every step rescaled to the ground truth's (TartanVO protocol), rotation
error per frame (RPE, 1 frame), mean estimated translation and rotation per frame, frames/s
(``_accuracy_methods``). A score that cannot be computed is "n/a" with its reason in a footnote
(``_accuracy_report``). The markdown table is printed; the JSON record (provenance, model dir and its
sha256s, every sequence's scores and reasons, run times) goes to benchmarks/results/accuracy_<date>.json.

    python -m benchmarks.accuracy                                     # the bundled default model
    python -m benchmarks.accuracy --model DIR --markdown table.md
    python -m benchmarks.accuracy --model DIR --skip-shared --synthetic-sequences 1 --synthetic-frames 8
"""

from __future__ import annotations

import datetime as dt
import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Optional

import cv2
import typer

from mvoformer.runtime.contract import MANIFEST_NAME
from mvoformer.runtime.errors import one_line_errors
from mvoformer.runtime.model_dir import ModelError, ModelSpec, load_model_dir, sha256_file

from benchmarks import _accuracy_options as opt
from benchmarks import _accuracy_report as report
from benchmarks._accuracy_methods import METHODS, METRICS, run_and_score
from benchmarks._accuracy_sequences import (SHARED_CLIPS, SYNTHETIC_SEED, EvalSequence, gt_motion, load_shared,
                                            synthetic_set)
from benchmarks._common import ROOT, provenance
from benchmarks.classical import parse_size

RESULTS = ROOT / "benchmarks" / "results"


@dataclass(frozen=True)
class AccuracyOptions:
    model: Path | None = None  # None: the bundled default model
    synthetic_sequences: int = 6
    synthetic_frames: int = 60
    synthetic_size: tuple[int, int] = (240, 320)  # (height, width) rendered; the runtime resizes / crops
    synthetic_seed: int = SYNTHETIC_SEED
    threads: int = 2
    device: str = "auto"
    skip_shared: bool = False
    data_root: Path = opt.SHARED_DATA
    datasets: tuple[str, ...] = field(default_factory=lambda: tuple(c.name for c in SHARED_CLIPS))
    max_frames: int | None = None  # per shared clip
    t_max_diff: float = 0.01  # s, ground-truth association

    def __post_init__(self) -> None:
        if self.synthetic_sequences < 0 or self.synthetic_frames < 2 or self.threads < 1:
            raise ValueError("--synthetic-sequences must be >= 0, --synthetic-frames >= 2 and --threads >= 1")
        if self.max_frames is not None and self.max_frames < 2:
            raise ValueError(f"--max-frames must be at least 2, got {self.max_frames}")
        known = {c.name for c in SHARED_CLIPS}
        unknown = [d for d in self.datasets if d not in known]
        if unknown:
            raise ValueError(f"--datasets: unknown clip(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})")


def log(message: str) -> None:
    typer.echo(message, err=True)


def load_model(path: Path | None) -> ModelSpec:
    try:
        return load_model_dir(path)
    except ModelError as error:
        if path is None:
            raise ModelError(f"{error} (the bundled default model is not there: pass --model DIR)") from None
        raise


def model_record(spec: ModelSpec, default: bool) -> dict:
    graphs = spec.manifest["graphs"]
    return {"dir": str(spec.path), "default": default, "configuration": spec.configuration.value,
            "flow_source": spec.flow_source.value, "input_size": list(spec.input_size),
            "manifest_sha256": sha256_file(spec.path / MANIFEST_NAME),
            "graphs": {g.value: {"file": p.name, "sha256": graphs[g.value]["sha256"], "bytes": p.stat().st_size}
                       for g, p in spec.graphs.items()},
            "checkpoints": spec.manifest.get("checkpoints"), "package_version": spec.manifest.get("package_version")}


def evaluate_sequence(seq: EvalSequence, spec: ModelSpec, opts: AccuracyOptions) -> dict:
    """Both methods on one sequence -> its record (see `_accuracy_methods.run_and_score`)."""
    record = {"name": seq.name, "group": seq.group, "static": seq.static, "frames": len(seq), "error": None,
              "info": seq.info, "gt": gt_motion(seq.ground_truth, seq.timestamps, opts.t_max_diff),
              "seconds": {"load": seq.load_seconds}, "methods": {}}
    for method in METHODS:
        result = run_and_score(method, seq, spec, opts.device, opts.threads, opts.t_max_diff)
        record["methods"][method] = result
        record["seconds"][method] = result["seconds"]
    times = ", ".join(f"{m} {record['seconds'][m]:.1f} s" for m in METHODS)
    log(f"{seq.name}: {len(seq)} frames; load {seq.load_seconds:.1f} s, {times}")
    return record


def failed_sequence(name: str, group: str, reason: str, static: bool = False) -> dict:
    """The record of a sequence that could not be read: every score None with the reason."""
    method = {"metrics": {m: None for m in METRICS}, "errors": {m: reason for m in METRICS}, "error": reason}
    return {"name": name, "group": group, "static": static, "frames": 0, "error": reason, "info": {}, "gt": None,
            "seconds": {}, "methods": {m: dict(method) for m in METHODS}}


def shared_records(spec: ModelSpec, opts: AccuracyOptions) -> list[dict]:
    records = []
    for clip in SHARED_CLIPS:
        if clip.name not in opts.datasets:
            continue
        try:
            seq = load_shared(opts.data_root, clip, opts.max_frames)
        except Exception as error:  # noqa: BLE001 - an absent or broken clip is a row of n/a, not a crash
            reason = " ".join(str(error).split()) or type(error).__name__
            log(f"{clip.name}: not evaluated: {reason}")
            records.append(failed_sequence(clip.name, clip.name, reason, clip.static))
            continue
        records.append(evaluate_sequence(seq, spec, opts))
    return records


def run_accuracy(opts: AccuracyOptions) -> dict:
    """Evaluate every sequence; returns the JSON record (its ``markdown`` is the README table)."""
    spec = load_model(opts.model)
    threads = cv2.getNumThreads()
    cv2.setNumThreads(opts.threads)  # DIS flow (both the DIS models and the baseline) on the same cores as ORT
    try:
        records = [] if opts.skip_shared else shared_records(spec, opts)
        for seq in synthetic_set(opts.synthetic_sequences, opts.synthetic_frames, opts.synthetic_size,
                                 opts.synthetic_seed):
            records.append(evaluate_sequence(seq, spec, opts))
    finally:
        cv2.setNumThreads(threads)
    rows = report.make_rows(records)
    model_line = "the default model" if opts.model is None else f"model dir {spec.path.name}"
    rec = provenance()
    rec["benchmark"] = "accuracy"
    rec["model"] = model_record(spec, opts.model is None)
    rec["protocol"] = {
        "methods": {"network": "runtime.Odometry, scale network (translation as predicted)",
                    "classical": "runtime.Odometry with ClassicalMotion at the model's input size, unit steps"},
        "ate_sim3_m": "ATE RMSE after Umeyama Sim(3) alignment",
        "ate_gt_scale_m": "ATE RMSE, every estimated step rescaled to the GT step first (TartanVO), Sim(3)",
        "rpe_rot_deg": "mean RPE rotation, delta 1 frame, no alignment",
        "mean_translation": "mean |t| of the raw estimated motions per frame (network scale)",
        "mean_rotation_deg": "mean rotation angle of the raw estimated motions per frame",
        "fps": "frames / seconds of the tracking loop (decoding, rendering and model loading excluded)",
        "t_max_diff": opts.t_max_diff,
        "synthetic": {"seeds": [opts.synthetic_seed + i for i in range(opts.synthetic_sequences)],
                      "training_seeds": "2026 * 100003 + i, i < 80 (python -m mvoformer.models.synthetic --seed 2026)"},
    }
    rec["sequences"] = records
    rec["rows"] = [r.as_dict() for r in rows]
    rec["markdown"] = report.markdown(rows, records, model_line)
    return rec


def default_json() -> Path:
    return RESULTS / f"accuracy_{dt.date.today().isoformat()}.json"


def _jsonable(value):
    return str(value) if isinstance(value, Path) else list(value) if isinstance(value, tuple) else value


app = typer.Typer(add_completion=False, pretty_exceptions_show_locals=False,
                  help="ATE / rotation error of the default model beside the classical baseline: the README table.")


@app.command()
@one_line_errors
def main_command(
    model: Optional[Path] = typer.Option(None, "--model", help="A model directory (default: the bundled model)."),
    synthetic_sequences: int = opt.SYNTHETIC_SEQUENCES,
    synthetic_frames: int = opt.SYNTHETIC_FRAMES,
    synthetic_size: str = opt.SYNTHETIC_SIZE,
    synthetic_seed: int = typer.Option(SYNTHETIC_SEED, "--synthetic-seed", help="Seed of the first synthetic "
                                       "sequence (training used 2026 * 100003 + i)."),
    threads: int = opt.THREADS,
    device: str = typer.Option("auto", "--device", help="ORT device: auto, cpu, cuda, ..."),
    skip_shared: bool = opt.SKIP_SHARED,
    data_root: Path = opt.DATA_ROOT,
    datasets: str = typer.Option(",".join(c.name for c in SHARED_CLIPS), "--datasets",
                                 help="Comma list of shared clips to evaluate."),
    max_frames: Optional[int] = opt.MAX_FRAMES,
    t_max_diff: float = typer.Option(0.01, "--t-max-diff", help="Max timestamp difference to match GT (s)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Record path (default: "
                                            "benchmarks/results/accuracy_<date>.json)."),
    markdown_out: Optional[Path] = typer.Option(None, "--markdown", help="Also write the table to this file."),
) -> None:
    """Evaluate, print the markdown table, write the JSON record."""
    opts = AccuracyOptions(model, synthetic_sequences, synthetic_frames, parse_size(synthetic_size), synthetic_seed,
                           threads, device, skip_shared, data_root,
                           tuple(d.strip() for d in datasets.split(",") if d.strip()), max_frames, t_max_diff)
    t0 = time.perf_counter()
    record = run_accuracy(opts)
    record["wall_seconds"] = round(time.perf_counter() - t0, 1)
    record["options"] = {k: _jsonable(v) for k, v in asdict(opts).items()}
    out = json_out or default_json()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=1) + "\n")
    if markdown_out is not None:
        markdown_out.parent.mkdir(parents=True, exist_ok=True)
        markdown_out.write_text(record["markdown"] + "\n")
    typer.echo(record["markdown"])
    typer.echo(f"\nrecord: {out}" + (f"; table: {markdown_out}" if markdown_out else ""))


def main() -> None:
    app()


if __name__ == "__main__":
    sys.exit(main())
