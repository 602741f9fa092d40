"""Statistics, the load average and the markdown table of benchmarks/fps.py (numpy only)."""

from __future__ import annotations

import os

import numpy as np

from benchmarks import _fps_precision as precision

# Row labels: what each stage does per pair, so the two sides read side by side.
ORT_LABELS = {
    "preprocess": "preprocess (1 frame)",
    "flow_features": "flow_features graph (fnet, 1 frame)",
    "flow": "flow graph (cnet, corr, updates, 1 upsampling)",
    "dis_flow": "DIS flow (OpenCV)",
    "dino": "dino graph (1 frame)",
    "decoder": "pose network graph (decoder.onnx)",
    "backend": "back end (none: the network alone)",
    "overhead": "runtime overhead (chain, copies)",
}
TORCH_LABELS = {
    "preprocess": "preprocess (1 frame)",
    "sea_raft": "Sea-RAFT forward_all_iterations",
    "sea_raft.fnet": "  fnet (2 frames)",
    "sea_raft.cnet": "  cnet + init_conv",
    "sea_raft.corr": "  correlation pyramid + lookups",
    "sea_raft.updates": "  update block + flow head",
    "sea_raft.upsample": "  convex upsampling (every iteration)",
    "sea_raft.other": "  other (padding, grids, unpad)",
    "dis_flow": "DIS flow (OpenCV)",
    "dino": "DINOv3 (1 frame; the previous one's tokens kept, as infer.py)",
    "decoder": "MVOFormer pose network",
    "decoder.resnet": "  ResNet-50 on flow + intrinsics",
    "decoder.encoder": "  deformable encoder",
    "decoder.decoder": "  pose decoder (+ motion-semantic block)",
    "decoder.head": "  pose heads",
    "decoder.other": "  other (projections, positions)",
}


def stats(seconds: list[float]) -> dict[str, float]:
    """Milliseconds: median, p90 (linear interpolation), mean, min, max, count."""
    ms = np.asarray(seconds, dtype=np.float64) * 1e3
    return {"median_ms": float(np.median(ms)), "p90_ms": float(np.percentile(ms, 90)), "mean_ms": float(ms.mean()),
            "min_ms": float(ms.min()), "max_ms": float(ms.max()), "n": int(ms.size)}


def side_summary(steps: list, labels: dict[str, str], with_overhead: bool) -> dict:
    """Per-stage and end-to-end statistics of one side's timed steps (``_fps_ort.Step``)."""
    stages = sorted({k for s in steps for k in s.stages}, key=lambda k: list(labels).index(k) if k in labels else 99)
    per_stage = {k: [s.stages.get(k, 0.0) for s in steps] for k in stages}
    if with_overhead:
        per_stage["overhead"] = [max(s.seconds - sum(s.stages.values()), 0.0) for s in steps]
    e2e = [s.seconds for s in steps]
    return {"end_to_end": stats(e2e), "fps": len(e2e) / sum(e2e), "fps_from_median": 1.0 / float(np.median(e2e)),
            "stages": {k: stats(v) for k, v in per_stage.items()},
            "per_pair_ms": [round(v * 1e3, 2) for v in e2e]}


def load_average() -> list[float] | None:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


def _row(label: str, s: dict, e2e: float) -> str:
    return f"| {label} | {s['median_ms']:.1f} | {s['p90_ms']:.1f} | {100 * s['median_ms'] / e2e:.0f} % |"


def markdown(record: dict) -> str:
    """The README table: a summary (both sides) and where the time goes (per stage)."""
    m, ort, tch = record["machine"], record["ort"], record.get("torch")
    h, w = record["model"]["input_size"]
    load = m.get("load_average") or {}
    machine = f"{m.get('cpu_model') or m['processor']} ({m['cpus']} logical CPUs"
    machine += f", shared, load average {load['timed']})" if load.get("timed") else ")"
    versions = f"onnxruntime {record['versions']['onnxruntime']} ({', '.join(record['providers'])})"
    if record["versions"].get("torch"):
        versions += f", torch {record['versions']['torch']}"
    design = record["design"]
    head = (f"{h}x{w}, {record['threads']} threads, {machine}, {versions}; {design['pairs']} pairs of "
            f"{record['frames']['name']} after {design['warmup']} warm-up pairs.")
    lines = [head, "", "| per frame | ORT (mvoformer.runtime) | torch eager, official style | ORT speed-up |",
             "|---|---|---|---|"]
    cmp = record.get("comparison") or {}

    def pair(key: str, fmt: str) -> str:
        a = ort["end_to_end"][key]
        b = "—" if tch is None else format(tch["end_to_end"][key], fmt)
        ratio = "—" if tch is None else f"{tch['end_to_end'][key] / a:.2f}x"
        return f"{format(a, fmt)} | {b} | {ratio}"

    lines.append(f"| latency median (ms) | {pair('median_ms', '.0f')} |")
    lines.append(f"| latency p90 (ms) | {pair('p90_ms', '.0f')} |")
    fps_t = "—" if tch is None else f"{tch['fps']:.2f}"
    lines.append(f"| FPS (pairs / total time) | {ort['fps']:.2f} | {fps_t} | |")
    probes = record["memory"].get("probes") or {}
    rss_o = probes.get("ort", {}).get("peak_rss_mb")
    rss_t = probes.get("torch", {}).get("peak_rss_mb")
    lines.append(f"| peak RSS, own process (MB) | {_mb(rss_o)} | {_mb(rss_t)} | |")
    params = record["parameters"]
    total = (params.get("torch") or {}).get("total")
    lines.append(f"| parameters | {_count(sum(params['onnx_initializers'].values()))} (initializers) | "
                 f"{_count(total)} | |")
    if cmp.get("parity"):
        p = cmp["parity"]
        lines.append("")
        lines.append(f"Motions ORT vs torch over {p['pairs']} pairs: max abs difference {p['max_abs']:.2e} "
                     f"(rel {p['rel']:.1e}, tolerance {p['tolerance']:.0e}): {'equal' if p['equal'] else 'NOT EQUAL'}.")
    lines += precision.markdown(record)
    lines += ["", "| side | stage | median ms | p90 ms | share |", "|---|---|---|---|---|"]
    reduced = [(f"ORT {name}", r["ort"], ORT_LABELS) for name, r in (record.get("precisions") or {}).items()]
    for side, summary, labels in (("ORT", ort, ORT_LABELS), *reduced, ("torch", tch, TORCH_LABELS)):
        if summary is None:
            continue
        e2e = summary["end_to_end"]["median_ms"]
        for key, s in summary["stages"].items():
            lines.append(f"| {side} " + _row(labels.get(key, key), s, e2e))
        lines.append(f"| {side} | **end to end** | **{e2e:.1f}** | **{summary['end_to_end']['p90_ms']:.1f}** | |")
    return "\n".join(lines)


def _mb(v: float | None) -> str:
    return "—" if v is None else f"{v:.0f}"


def _count(n: int | None) -> str:
    return "—" if n is None else f"{n / 1e6:.1f} M"
