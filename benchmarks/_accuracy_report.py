"""The accuracy table: per-sequence records -> rows (shared clips, synthetic per kind, synthetic mean) ->
markdown with a line per method under each row, a footnote for every cell that could not be computed.

A row over several sequences holds the mean of each score over the sequences where it was computed;
a sequence left out of a mean is named in a footnote on that cell.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from benchmarks._accuracy_methods import METHODS, METRICS

METHOD_LABELS = {"network": "MVOFormer", "network_ba": "MVOFormer + back end", "classical": "classical",
                 "classical_ba": "classical + back end"}
METHOD_SHORT = {"network": "net", "network_ba": "net+BA", "classical": "cv", "classical_ba": "cv+BA"}
METRIC_TITLES = {
    "ate_sim3_m": "ATE Sim(3), no GT scale, m",
    "ate_gt_scale_m": "ATE GT scale m",
    "rpe_rot_deg": "rot. err. deg/frame",
    "mean_translation": "est. m/frame",
    "mean_rotation_deg": "est. deg/frame",
    "fps": "frames/s",
}
GT_KEYS = ("mean_translation_m", "mean_rotation_deg")
SYNTHETIC_MEAN = "synthetic mean"


@dataclass(frozen=True)
class Row:
    """One table row. values[method][metric]: float or None; left_out[method][metric]: 'sequence: reason'
    for each sequence whose score is missing from this row; gt: mean GT motion per frame."""

    label: str
    names: tuple[str, ...]
    frames: tuple[int, ...]
    gt: dict
    values: dict
    left_out: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"row": self.label, "sequences": list(self.names), "frames": list(self.frames), "gt": self.gt,
                "methods": {m: {"metrics": self.values[m], "left_out": self.left_out[m]} for m in self.values}}


def _mean(values: list) -> float | None:
    kept = [v for v in values if v is not None]
    return float(np.mean(kept)) if kept else None


def make_row(label: str, records: list[dict]) -> Row:
    values, left_out = {}, {}
    for method in METHODS:
        results = [r["methods"][method] for r in records]
        values[method] = {m: _mean([x["metrics"][m] for x in results]) for m in METRICS}
        left_out[method] = {m: [f"{r['name']}: {x['errors'][m]}" for r, x in zip(records, results)
                                if x["metrics"][m] is None] for m in METRICS}
    gt = {k: _mean([(r.get("gt") or {}).get(k) for r in records]) for k in GT_KEYS}
    frames = tuple(int(r.get("frames") or 0) for r in records)
    return Row(label, tuple(r["name"] for r in records), frames, gt, values, left_out)


def make_rows(records: list[dict]) -> list[Row]:
    """A row per group in the order first seen (shared clips: one sequence each; synthetic: one per kind),
    then the mean over every synthetic sequence."""
    groups: dict[str, list[dict]] = {}
    for r in records:
        groups.setdefault(r["group"], []).append(r)
    rows = [make_row(label, members) for label, members in groups.items()]
    synthetic = [r for r in records if r["group"].startswith("synthetic")]
    if synthetic:
        rows.append(make_row(SYNTHETIC_MEAN, synthetic))
    return rows


def fmt(value: float | None, metric: str) -> str:
    if value is None:
        return "n/a"
    return f"{value:.1f}" if metric == "fps" else f"{value:.3g}"


def _frames_cell(frames: tuple[int, ...]) -> str:
    if len(frames) == 1:
        return str(frames[0])
    return f"{len(frames)} × {frames[0]}" if len(set(frames)) == 1 else f"{sum(frames)} ({len(frames)} seq.)"


class Footnotes:
    """Numbered footnotes, one per distinct text."""

    def __init__(self) -> None:
        self.texts: list[str] = []

    def ref(self, texts: list[str]) -> str:
        numbers = []
        for text in texts:
            if text not in self.texts:
                self.texts.append(text)
            n = self.texts.index(text) + 1
            if n not in numbers:
                numbers.append(n)
        return " " + "".join(f"[{n}]" for n in numbers) if numbers else ""

    def lines(self) -> list[str]:
        return [f"- [{i}] {t}" for i, t in enumerate(self.texts, 1)]


def markdown_table(rows: list[Row], notes: Footnotes) -> list[str]:
    """A line per row and method: the row's label and ground truth on its first line only."""
    header = ["sequence", "frames", "GT m/frame", "GT deg/frame", "method"] + [METRIC_TITLES[m] for m in METRICS]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * 2 + ["---:"] * 2 + ["---"] + ["---:"] * len(METRICS)) + "|"]
    for row in rows:
        for i, method in enumerate(METHODS):
            cells = [row.label, _frames_cell(row.frames), fmt(row.gt["mean_translation_m"], ""),
                     fmt(row.gt["mean_rotation_deg"], "")] if i == 0 else ["", "", "", ""]
            cells.append(METHOD_SHORT[method])
            cells += [fmt(row.values[method][m], m) + notes.ref(row.left_out[method][m]) for m in METRICS]
            lines.append("| " + " | ".join(cells) + " |")
    return lines


def static_lines(records: list[dict]) -> list[str]:
    """The static-clip figure: estimated motion per frame beside the ground truth's."""
    out = []
    for r in records:
        if not r.get("static"):
            continue
        gt = r.get("gt") or {}
        net, cv = (r["methods"][m]["metrics"] for m in ("network", "classical"))
        if gt.get("mean_translation_m") is None or net["mean_translation"] is None:
            out.append(f"Static clip {r['name']}: the estimated motion per frame could not be computed.")
            continue
        text = (f"Static clip {r['name']}: the ground truth moves {1e3 * gt['mean_translation_m']:.2f} mm and "
                f"{gt['mean_rotation_deg']:.3f} deg per frame ({1e3 * gt['path_length_m']:.1f} mm of path, "
                f"{1e3 * gt['displacement_m']:.1f} mm first to last); "
                f"MVOFormer estimates {1e3 * net['mean_translation']:.2f} mm and {net['mean_rotation_deg']:.3f} deg "
                f"per frame (network scale)")
        if cv["mean_translation"] is not None:
            run = r["methods"]["classical"].get("run") or {}
            reasons = ", ".join(f"{k} {n}" for k, n in (run.get("degenerate_by_reason") or {}).items())
            why = f"; degenerate pairs of {run['pairs']}: {reasons}" if reasons else ""
            text += (f", the classical baseline {cv['mean_translation']:.3f} (unit steps{why}) and "
                     f"{cv['mean_rotation_deg']:.3f} deg per frame")
        out.append(text + ".")
    return out


def markdown(rows: list[Row], records: list[dict], model_line: str) -> str:
    """The README block: table, legend, static-clip figure, footnotes."""
    notes = Footnotes()
    lines = markdown_table(rows, notes)
    lines += ["", f"net: {METHOD_LABELS['network']} ({model_line}, scale network, --backend none: the network's "
              "motions chained as the official code does); cv: classical OpenCV baseline (DIS flow, essential matrix, "
              "recoverPose; unit steps) on the same preprocessed frames; +BA: behind the geometric back end "
              "(--backend ba, mvo-run's default). ATE: RMSE after Sim(3) alignment, one global scale and no ground "
              "truth otherwise; GT scale: every estimated step rescaled to the ground-truth step first (TartanVO "
              "protocol); rot. err.: mean RPE rotation over consecutive frames; est. m/frame, deg/frame: mean raw "
              "motion per frame of the motion source (the back end's input); frames/s: tracking only. A footnote "
              "on a mean names the sequences left out of it."]
    static = static_lines(records)
    if static:
        lines += [""] + static
    if notes.texts:
        lines += [""] + notes.lines()
    return "\n".join(lines)
