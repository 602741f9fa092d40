"""ATE and rotation-error change of a model at reduced precision, on the accuracy benchmark's sequences.

The model (default: the bundled default model) is reduced by ``mvo-export --from-model`` (``_reduced``,
cached under ``~/.cache/mvoformer/fps/reduced`` with the fps benchmark's reduced models) to each precision
asked for: on the CPU int8, in every graph unless ``--speed-checked`` (then only where int8 measured faster
on this CPU, as a plain mvo-export keeps it; the default model's one graph measured 1.05x on an AMD EPYC
without VNNI/AMX, at the threshold); fp16 needs a GPU ``--device``. The sequences and the protocol are those of ``python -m benchmarks.accuracy``
(``_accuracy_precision``), with and without the back end; the markdown tables are printed and the JSON
record (provenance, the models' graphs with their precision records, per-sequence scores, rows, the 5 %
ATE target) is written.

    python -m benchmarks.accuracy_precision                                     # default model, fp32 vs int8
    python -m benchmarks.accuracy_precision --skip-shared --synthetic-sequences 1 --synthetic-frames 8
"""

from __future__ import annotations

import datetime as dt
import json
import sys
import time
from pathlib import Path
from typing import Optional

import cv2
import typer

from mvoformer.runtime.errors import one_line_errors
from mvoformer.runtime.model_dir import DEFAULT_MODEL_DIR, load_model_dir

from benchmarks import _accuracy_options as opt
from benchmarks import _accuracy_precision as acc
from benchmarks._accuracy_sequences import SHARED_CLIPS, SYNTHETIC_SEED, load_shared, synthetic_set
from benchmarks._common import ROOT, provenance
from benchmarks._fps_models import default_cache_root
from benchmarks._fps_precision import parse
from benchmarks._reduced import reduced_model
from benchmarks.classical import parse_size

RESULTS = ROOT / "benchmarks" / "results"
HEADINGS = {"benchmark": "Accuracy benchmark protocol (runtime.Odometry with its default back end, scale network):",
            "network": "The network alone (no back end: its motions chained as the official code does):"}


def cache_root() -> Path:
    """The fps benchmark's cache of reduced models: one reduction of a model serves both benchmarks."""
    return default_cache_root() / "reduced"


def log(message: str) -> None:
    typer.echo(message, err=True)


def calibration_folders(models: dict[str, Path]) -> set[str]:
    """The folders the reduced models were calibrated on (their manifests' ``reduction.calibration``)."""
    folders = set()
    for directory in models.values():
        reduction = json.loads((Path(directory) / "manifest.json").read_text()).get("reduction") or {}
        folder = (reduction.get("calibration") or {}).get("folder")
        if folder:
            folders.add(Path(folder).resolve().name)
    return folders


def sequences(data_root: Path, skip_shared: bool, max_frames: int | None, count: int, frames: int,
              size: tuple[int, int], seed: int, calibrated_on: set[str] = frozenset()):
    """The shared clips that are there (one line each for those that are not, and for the clip a reduced
    model was calibrated on: scoring it there would flatter int8), then the synthetic set."""
    if not skip_shared:
        for clip in SHARED_CLIPS:
            if clip.name in calibrated_on:
                log(f"{clip.name}: not evaluated: the reduced models were calibrated on its frames")
                continue
            try:
                yield load_shared(data_root, clip, max_frames)
            except Exception as error:  # noqa: BLE001 - an absent clip is left out with its reason
                log(f"{clip.name}: not evaluated: {' '.join(str(error).split())}")
    yield from synthetic_set(count, frames, size, seed)


def model_entry(directory: Path) -> dict:
    manifest = json.loads((directory / "manifest.json").read_text())
    return {"dir": str(directory), "reduction": manifest.get("reduction"),
            "graphs": {g: {"sha256": e["sha256"], "precision": e.get("precision", {"numerics": "fp32"})}
                       for g, e in manifest["graphs"].items()}}


app = typer.Typer(add_completion=False, pretty_exceptions_show_locals=False,
                  help="ATE / rotation-error change of a model at reduced precision (accuracy benchmark protocol).")


@app.command()
@one_line_errors
def main_command(
    model: Optional[Path] = typer.Option(None, "--model", help="An fp32 model directory (default: the bundled model)."),
    precision: str = typer.Option("int8", "--precision", help="Reduced precisions, comma list (fp16: GPU devices)."),
    speed_checked: bool = typer.Option(False, "--speed-checked", help="int8 only where it measured faster on this "
                                       "CPU (mvo-export's default), not in every graph."),
    synthetic_sequences: int = opt.SYNTHETIC_SEQUENCES,
    synthetic_frames: int = opt.SYNTHETIC_FRAMES,
    synthetic_size: str = opt.SYNTHETIC_SIZE,
    skip_shared: bool = opt.SKIP_SHARED,
    data_root: Path = opt.DATA_ROOT,
    max_frames: Optional[int] = opt.MAX_FRAMES,
    threads: int = opt.THREADS,
    device: str = typer.Option("cpu", "--device", help="ORT device: cpu, cuda, tensorrt."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Record path (default: "
                                            "benchmarks/results/accuracy_precision_<date>.json)."),
) -> None:
    """Evaluate at every precision, print the table, write the JSON record."""
    t0 = time.perf_counter()
    precisions = parse(precision, device)[1:]
    if not precisions:
        raise ValueError("--precision: name at least one reduced precision (int8, fp16)")
    source = Path(model) if model is not None else DEFAULT_MODEL_DIR
    load_model_dir(source)  # a broken directory fails here, in one line
    models = {"fp32": source, **{p.value: reduced_model(source, p.value, not speed_checked, threads, cache_root(), log)
                                 for p in precisions}}
    threads_before = cv2.getNumThreads()
    cv2.setNumThreads(threads)  # DIS flow on the same cores as ORT, as benchmarks.accuracy
    try:
        records = acc.evaluate(sequences(data_root, skip_shared, max_frames, synthetic_sequences, synthetic_frames,
                                         parse_size(synthetic_size), SYNTHETIC_SEED, calibration_folders(models)),
                               models, device, threads, 0.01, log)
    finally:
        cv2.setNumThreads(threads_before)
    if not records:
        raise ValueError("no sequence was evaluated (no shared clip found and --synthetic-sequences 0)")
    tables = {protocol: acc.rows(records, protocol) for protocol in acc.PROTOCOLS}
    markdown = "\n\n".join(f"{HEADINGS[protocol]}\n\n{acc.markdown(table)}" for protocol, table in tables.items())
    record = provenance()
    record.update({"benchmark": "accuracy_precision", "device": device, "threads": threads,
                   "int8": "speed-checked" if speed_checked else "every graph",
                   "left_out_as_calibration": sorted(calibration_folders(models)),
                   "models": {p: model_entry(d) for p, d in models.items()}, "sequences": records, "rows": tables,
                   "target": acc.target(tables["benchmark"]), "target_network_alone": acc.target(tables["network"]),
                   "markdown": markdown, "wall_seconds": round(time.perf_counter() - t0, 1)})
    out = json_out or RESULTS / f"accuracy_precision_{dt.date.today().isoformat()}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=1) + "\n")
    typer.echo(record["markdown"])
    for key, what in (("target", "accuracy benchmark protocol"), ("target_network_alone", "network alone")):
        t = record[key]
        if t["max_abs_ate_change"] is not None:
            typer.echo(f"largest ATE change, {what}: {100 * t['max_abs_ate_change']:.1f} % (target <= "
                       f"{100 * t['target']:.0f} %: {'met' if t['met'] else 'NOT met'})")
    typer.echo(f"record: {out}")


def main() -> None:
    app()


if __name__ == "__main__":
    sys.exit(main())
