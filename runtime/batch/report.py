"""The batch's one report: a row per sequence (frames, FPS, ATE and RPE where it has ground truth, or its
error), then the mean, median and worst of each column; as ``report.json`` and as the table printed.

The figures are those of each sequence's summary (`record.run_record`: mvo-eval's ATE rmse after Sim(3)
alignment, RPE rmse over consecutive frames); a statistic covers the sequences that have the figure.
"""

from __future__ import annotations

import statistics

from mvoformer.runtime.batch.task import Status

# (key, column title, format, worst is the largest?)
COLUMNS = (("frames", "frames", "{:.0f}", False), ("fps", "FPS", "{:.2f}", False),
           ("ate_rmse", "ATE m", "{:.4f}", True), ("rpe_trans_rmse", "RPE m", "{:.4f}", True),
           ("rpe_rot_rmse", "RPE deg", "{:.4f}", True))
FINISHED = (Status.DONE.value, Status.KEPT.value)


def figures(record: dict) -> dict:
    """A sequence's row: its frames and FPS, and ATE / RPE rmse where it was evaluated."""
    row = {"frames": record.get("frames"), "fps": record.get("fps"), "ate_rmse": None, "rpe_trans_rmse": None,
           "rpe_rot_rmse": None}
    evaluation = record.get("evaluation") or {}
    if "ate" in evaluation:
        row["ate_rmse"] = evaluation["ate"]["rmse"]
    if evaluation.get("rpe"):
        row["rpe_trans_rmse"] = evaluation["rpe"]["trans"]["rmse"]
        row["rpe_rot_rmse"] = evaluation["rpe"]["rot_deg"]["rmse"]
    return row


def aggregate(rows: list[dict]) -> dict:
    """{column: {mean, median, worst, count}} over the rows that have the column (worst: the largest error,
    the fewest frames, the lowest FPS)."""
    out = {}
    for key, _, _, larger_is_worse in COLUMNS:
        values = [r[key] for r in rows if r.get(key) is not None]
        if values:
            out[key] = {"mean": statistics.fmean(values), "median": statistics.median(values),
                        "worst": max(values) if larger_is_worse else min(values), "count": len(values)}
    return out


def batch_report(records: list[dict], **run: object) -> dict:
    """``report.json``: the run's facts (``run``: engine, wall time, ...), the counts, the aggregate and a
    row per sequence (failed ones with their error and messages; the others name their summary file)."""
    sequences = []
    for record in records:
        entry = {"name": record["name"], "status": record["status"], "input": record["input"]}
        if record["status"] in FINISHED:
            entry.update(figures(record), summary=f"{record['name']}/summary.json")
        else:
            entry.update({k: record[k] for k in ("error", "messages", "traceback", "host") if k in record})
        sequences.append(entry)
    finished = [s for s in sequences if s["status"] in FINISHED]
    counts = {status.value: sum(s["status"] == status.value for s in sequences) for status in Status}
    return dict(run, counts=dict(counts, sequences=len(sequences)), aggregate=aggregate(finished),
                sequences=sequences)


def format_table(report: dict) -> str:
    """The printed report: a row per sequence (an error as the rest of its line), the statistics, a total."""
    rows = report["sequences"]
    width = max([len(r["name"]) for r in rows] + [len("sequence")]) + 2
    lines = [f"{'sequence':<{width}}{'status':<9}" + "".join(f"{title:>10}" for _, title, _, _ in COLUMNS)]
    for r in rows:
        if r["status"] in FINISHED:
            lines.append(f"{r['name']:<{width}}{r['status']:<9}" + _cells(r))
        else:
            lines.append(f"{r['name']:<{width}}{r['status']}: {r.get('error') or 'stopped by Ctrl-C, a rerun does it'}")
    for stat in ("mean", "median", "worst"):
        values = {k: v[stat] for k, v in report["aggregate"].items()}
        lines.append(f"{stat:<{width}}{'':<9}" + _cells(values))
    return "\n".join(lines)


def _cells(values: dict) -> str:
    return "".join(f"{fmt.format(values[k]) if values.get(k) is not None else '-':>10}"
                   for k, _, fmt, _ in COLUMNS)
