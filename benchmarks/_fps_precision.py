"""The precision axis of benchmarks/fps.py: the same model at int8 (CPU) or fp16 (GPU) beside fp32.

Each reduced precision is its own ORT side (``ort-int8``, ``ort-fp16``), made from the fp32 model directory
by ``mvo-export --from-model`` (``_reduced.reduced_model``) and interleaved with the other sides in the
same ABBA blocks. Its record holds the side's timings, its speed-up over ORT fp32 and over the torch side,
its motions against ORT fp32 on the benchmark's own frames (end to end, every pair), and what its manifest
says per graph: the numerics, the quantised operators, the deviation from fp32 measured on the
calibration frames and, for int8, the speed-up measured at export. numpy only.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mvoformer.export.parity import parity, rotation_difference_deg
from mvoformer.runtime.precision import Precision

GPU_DEVICES = ("cuda", "tensorrt")


def parse(text: str, device: str) -> tuple[Precision, ...]:
    """``--precision fp32,int8`` -> (FP32, INT8); fp32 always first (the baseline); fp16 needs a GPU device."""
    try:
        asked = [Precision(p.strip().lower()) for p in text.split(",") if p.strip()]
    except ValueError:
        raise ValueError(f"--precision {text}: each must be one of {', '.join(p.value for p in Precision)}") from None
    if Precision.FP16 in asked and device not in GPU_DEVICES:
        raise ValueError(f"--precision fp16 needs --device {' or '.join(GPU_DEVICES)} (fp16 graphs are for GPUs)")
    return (Precision.FP32, *dict.fromkeys(p for p in asked if p is not Precision.FP32))


def side(precision: Precision) -> str:
    return "ort" if precision is Precision.FP32 else f"ort-{precision.value}"


def model_record(model_dir: Path) -> dict:
    """What the reduced directory's manifest says per graph, and its end-to-end deviation on calibration."""
    manifest = json.loads((Path(model_dir) / "manifest.json").read_text())
    graphs = {}
    for name, entry in manifest["graphs"].items():
        p = entry["precision"]
        graphs[name] = {"sha256": entry["sha256"], "numerics": p["numerics"], "quantised_ops": p.get("quantised_ops"),
                        "deviation": p.get("deviation"), "speed_at_export": p.get("speed"), "why": p.get("why")}
    reduction = manifest["reduction"]
    return {"dir": str(model_dir), "graphs": graphs, "calibration": reduction["calibration"],
            "end_to_end_on_calibration": reduction["end_to_end"], "export_machine": reduction["machine"]}


def summary(precision: Precision, record: dict, side_summary: dict, motions: dict, model_dir: Path) -> dict:
    """The record of one reduced precision (see the module docstring)."""
    ms = side_summary["end_to_end"]["median_ms"]
    got, want = motions[side(precision)], motions["ort"]
    rotation = rotation_difference_deg(got, want)
    tch = record.get("torch")
    return {"model": model_record(model_dir), "ort": side_summary,
            "speedup_vs_ort_fp32": record["ort"]["end_to_end"]["median_ms"] / ms,
            "speedup_vs_torch": None if tch is None else tch["end_to_end"]["median_ms"] / ms,
            "motion_vs_ort_fp32": {"pairs": int(len(got)), **parity(got, want).as_dict(),
                                   "rotation_difference_deg_max": float(rotation.max())}}


def markdown(record: dict) -> list[str]:
    """The precision table: one row per precision, fp32 first."""
    rows = record.get("precisions") or {}
    if not rows:
        return []
    tch = record.get("torch")
    lines = ["", "| ORT precision | graphs at that precision | latency median (ms) | p90 (ms) | vs ORT fp32 | "
             "vs torch official | motion vs ORT fp32 (rel; max rotation difference) |", "|---|---|---|---|---|---|---|"]
    fp32 = record["ort"]["end_to_end"]
    vs_torch = "—" if tch is None else f"{tch['end_to_end']['median_ms'] / fp32['median_ms']:.2f}x"
    lines.append(f"| fp32 | all | {fp32['median_ms']:.0f} | {fp32['p90_ms']:.0f} | 1.00x | {vs_torch} | — |")
    for name, r in rows.items():
        e2e = r["ort"]["end_to_end"]
        reduced = [g for g, v in r["model"]["graphs"].items() if v["numerics"] == name] or ["none"]
        m = r["motion_vs_ort_fp32"]
        vs = "—" if r["speedup_vs_torch"] is None else f"{r['speedup_vs_torch']:.2f}x"
        lines.append(f"| {name} | {', '.join(reduced)} | {e2e['median_ms']:.0f} | {e2e['p90_ms']:.0f} | "
                     f"{r['speedup_vs_ort_fp32']:.2f}x | {vs} | {m['rel']:.2g}; {m['rotation_difference_deg_max']:.3f} deg |")
    return lines
