"""The accuracy cost of reduced precision: a model at fp32 and at each reduced precision on the accuracy
benchmark's sequences, by its own protocol, and the relative change of every score.

Each sequence is decoded (or rendered) once; the network runs on it at every precision under two
protocols, each a method of ``benchmarks.accuracy`` (`_accuracy_methods.run_and_score`): ``benchmark``,
its ``network_ba`` (``runtime.Odometry`` with the default back end, ``--scale network``, what mvo-run
gives), and ``network``, the same without a back end (``backend="none"``: the network's motions chained as
the official code does). The back end refines the
rotations from flow tracks, so the second protocol is the direct cost of the reduced graphs, the first
what a user of ``mvo-run`` sees. Rows group the sequences as the accuracy table does (each shared clip,
each synthetic kind, the synthetic mean); a row's score is the mean over its sequences, its change
``(reduced - fp32) / fp32``. numpy, OpenCV and onnxruntime only.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from mvoformer.runtime.model_dir import load_model_dir

from benchmarks._accuracy_methods import run_and_score
from benchmarks._accuracy_sequences import EvalSequence

SCORES = ("ate_sim3_m", "ate_gt_scale_m", "rpe_rot_deg", "fps")
TITLES = {"ate_sim3_m": "ATE Sim(3) m", "ate_gt_scale_m": "ATE GT scale m", "rpe_rot_deg": "rot. err. deg/frame",
          "fps": "frames/s"}
ATE_SCORES = ("ate_sim3_m", "ate_gt_scale_m")
TARGET_ATE_CHANGE = 0.05  # issue 12: the default model in int8 changes the ATE by at most 5 %
PROTOCOLS = ("benchmark", "network")
METHODS = {"benchmark": "network_ba", "network": "network"}  # protocol -> benchmarks.accuracy's method


def evaluate(sequences: Iterable[EvalSequence], models: dict[str, Path], device: str, threads: int,
             t_max_diff: float, log=print) -> list[dict]:
    """Per sequence: {name, group, frames, scores: {protocol: {precision: {score: value or None}}}, errors}."""
    specs = {p: load_model_dir(d) for p, d in models.items()}
    records = []
    for seq in sequences:
        scores: dict = {p: {} for p in PROTOCOLS}
        errors: dict = {p: {} for p in PROTOCOLS}
        for protocol in PROTOCOLS:
            for precision, spec in specs.items():
                result = run_and_score(METHODS[protocol], seq, spec, device, threads, t_max_diff)
                scores[protocol][precision] = {k: result["metrics"][k] for k in SCORES}
                errors[protocol][precision] = {k: v for k, v in result["errors"].items() if k in SCORES}
        log(f"{seq.name}: " + "; ".join(f"{protocol} {p} ATE {_fmt(s['ate_sim3_m'])}" for protocol in PROTOCOLS
                                        for p, s in scores[protocol].items()))
        records.append({"name": seq.name, "group": seq.group, "frames": len(seq), "scores": scores, "errors": errors})
    return records


def rows(records: list[dict], protocol: str) -> list[dict]:
    """One row per group in the order first seen, then the synthetic mean: mean scores and changes."""
    groups: dict[str, list[dict]] = {}
    for r in records:
        groups.setdefault(r["group"], []).append(r)
    synthetic = [r for r in records if r["group"].startswith("synthetic")]
    if synthetic:
        groups["synthetic mean"] = synthetic
    return [_row(label, [m["scores"][protocol] for m in members], [m["name"] for m in members])
            for label, members in groups.items()]


def _row(label: str, members: list[dict], names: list[str]) -> dict:
    precisions = list(members[0])
    means = {p: {k: _mean([m[p][k] for m in members]) for k in SCORES} for p in precisions}
    base = means[precisions[0]]
    change = {p: {k: None if base[k] in (None, 0) or means[p][k] is None else (means[p][k] - base[k]) / base[k]
                  for k in SCORES} for p in precisions[1:]}
    return {"row": label, "sequences": names, "means": means, "change": change}


def target(table: list[dict]) -> dict:
    """The largest |ATE change| over every row, both ATE scores, each reduced precision."""
    changes = [abs(v) for r in table for c in r["change"].values() for k, v in c.items() if k in ATE_SCORES
               and v is not None]
    worst = max(changes) if changes else None
    return {"max_abs_ate_change": worst, "target": TARGET_ATE_CHANGE,
            "met": None if worst is None else worst <= TARGET_ATE_CHANGE}


def markdown(table: list[dict]) -> str:
    precisions = list(table[0]["means"])
    reduced = precisions[1:]
    header = ["sequence"] + [f"{TITLES[k]} {' / '.join(precisions)}" for k in SCORES]
    lines = ["| " + " | ".join(header) + " |", "|---" + "|---:" * len(SCORES) + "|"]
    for r in table:
        cells = [r["row"]]
        for k in SCORES:
            values = " / ".join(_fmt(r["means"][p][k], k) for p in precisions)
            shifts = ", ".join(_pct(r["change"][p][k]) for p in reduced)
            cells.append(f"{values} ({shifts})" if k != "fps" else values)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _mean(values: list) -> float | None:
    kept = [v for v in values if v is not None]
    return float(np.mean(kept)) if kept else None


def _fmt(value: float | None, score: str = "") -> str:
    if value is None:
        return "n/a"
    return f"{value:.1f}" if score == "fps" else f"{value:.4g}"


def _pct(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:+.1f} %"
