"""Where the back end's scale error is: before the first map, in the frames without a map, or within one.

On the real clips the back end's directions and rotations already beat the issue's target: its ATE with
every step set to the truth's length is below the target's (KITTI 01 0.030 m against 0.032, kitti_seq1
0.010 against 0.017, replays at stop 25), so what is left is the scale. This tool says which frames hold
it. Per clip and start offset it replays the default back end over the recorded pipeline (as
`backend_sensitivity` does), labels every frame by how the stage placed it while tracking (PnP on the map;
without one, before the first map started or after a map was lost), and scores the run again with the
step lengths of one part set to the truth's at the run's own median scale (an oracle, for diagnosis only),
then of all parts (the evaluator's ATE with ground-truth-scale steps). The drop each part gives is how much
of the ATE it holds. Also the drift: the slope of log(step / the truth's step) over the run, in % per run
(positive: the steps grow too long as the run goes on). Per clip it prints the geometric means over the
starts, the target beside them; the JSON record goes to benchmarks/results/backend_scale_<date>.json.

    python -m benchmarks.backend_scale --clip ~/data/kitti01_0000-0050 --clip ~/data/tartanair_P000_sample
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from mvoformer.runtime.backend.stage import BackendConfig, BundleAdjustment
from mvoformer.runtime.pose_chain import PoseChain, ScaleMode
from mvoformer.runtime.stage import FrameRecord
from mvoformer.runtime.trajectory import Trajectory

from benchmarks import backend_sensitivity as bs
from benchmarks._accuracy_methods import MethodRun, run_baseline, score
from benchmarks._common import provenance
from benchmarks.accuracy import AccuracyOptions
from benchmarks.backend_bound import ground_truth_per_frame

OFFSETS = tuple(range(0, 20, 2))  # the starts of the sensitivity records (backend_sensitivity_*_2026-12-22)
PARTS = ("before_map", "without_map", "with_map")
MOVING = 0.05  # a truth step shorter than this fraction of the run's median is a standstill: no ratio


def place_labels(records: list[FrameRecord], config: BackendConfig, offset: int) -> tuple[MethodRun, list[str]]:
    """The default back end over ``records[offset:]``, and for each frame after the first how the stage
    placed it while tracking: "with_map" (PnP), "before_map" (no map has started yet) or "without_map"."""
    labels: list[str] = []
    last = {"pnp": 0, "maps": 0, "frames": 0}

    def after(stage: BundleAdjustment, _chain) -> None:
        s = stage.stats
        if last["frames"]:  # the first frame starts the sequence: no step to label
            labels.append("with_map" if s["pnp"] > last["pnp"] else "before_map" if last["maps"] == 0 else "without_map")
        last.update(pnp=s["pnp"], maps=s["maps"], frames=last["frames"] + 1)

    return bs.replay(records, config, offset, after_push=after), labels


def true_lengths(motions: np.ndarray, truth_steps: np.ndarray, scale: float, chosen: np.ndarray) -> np.ndarray:
    """(N, 6) NED motions with the translation of each ``chosen`` (N,) one set to ``scale`` times the
    truth's step length (N,), its direction kept; a motion of no length is left as it is."""
    out = motions.copy()
    length = np.linalg.norm(out[:, :3], axis=1)
    pick = chosen & (length > 1e-12)
    out[pick, :3] *= (scale * truth_steps[pick] / length[pick])[:, None]
    return out


def chained(motions: np.ndarray, timestamps: np.ndarray) -> MethodRun:
    """(N, 6) motions -> the run whose trajectory chains them from the identity (N + 1 poses)."""
    chain = PoseChain(ScaleMode.NETWORK)
    poses = [chain.pose] + [chain.step(m) for m in motions]
    return MethodRun(Trajectory(np.stack(poses), np.asarray(timestamps), "camera"), motions, 1.0)


def drift_percent(steps: np.ndarray, truth_steps: np.ndarray) -> float | None:
    """The least-squares slope of log(step / truth step) over the run, times its length, in %: how much the
    scale grows (negative: shrinks) from its start to its end. Standstill steps (``MOVING``) left out."""
    moving = (truth_steps > MOVING * np.median(truth_steps)) & (steps > 0)
    if moving.sum() < 3:
        return None
    x = np.flatnonzero(moving)
    slope = np.polyfit(x, np.log(steps[moving] / truth_steps[moving]), 1)[0]
    return float(100.0 * slope * steps.size)


def measure_start(records: list[FrameRecord], gt: Trajectory, offset: int, t_max_diff: float,
                  config: BackendConfig = BackendConfig()) -> dict:
    """One start: the ATE as run, with the true lengths in each part and in all, the drift, the frames of
    each part."""
    run, labels = place_labels(records, config, offset)
    labels = np.array(labels)
    stamps = run.trajectory.timestamps
    truth = ground_truth_per_frame(gt, stamps, t_max_diff)
    out = {"ate_m": score(run, gt, t_max_diff)[0]["ate_sim3_m"], "frames": {p: int((labels == p).sum()) for p in PARTS}}
    if truth is None:
        out["why"] = "not every frame has a ground-truth pose within t_max_diff"
        return out
    steps = np.linalg.norm(np.diff(run.trajectory.positions, axis=0), axis=1)  # (N,)
    truth_steps = np.linalg.norm(np.diff(truth[:, :3, 3], axis=0), axis=1)
    moving = truth_steps > MOVING * np.median(truth_steps)
    scale = float(np.median(steps[moving] / truth_steps[moving])) if moving.any() else 1.0
    for part in (*PARTS, "all"):
        chosen = np.ones(labels.size, bool) if part == "all" else labels == part
        fixed = chained(true_lengths(run.motions, truth_steps, scale, chosen), stamps)
        out[f"true_{part}_m"] = score(fixed, gt, t_max_diff)[0]["ate_sim3_m"]
    out["drift_percent"] = drift_percent(steps, truth_steps)
    return out


def _geomean(values: list) -> float | None:
    """Over the starts that have a figure (the evaluator gives None where it cannot score)."""
    kept = [v for v in values if v is not None and v > 0]
    return bs._geomean(kept) if kept else None


def summarise(starts: dict) -> dict:
    """Per clip over its starts: geometric means of the ATEs, the mean drift and its share of starts up."""
    rows = list(starts.values())
    out = {key: _geomean([r.get(key) for r in rows]) for key in
           ("ate_m", *(f"true_{p}_m" for p in (*PARTS, "all")), "target_m")}
    drifts = [r["drift_percent"] for r in rows if r.get("drift_percent") is not None]
    out["drift_percent"] = float(np.mean(drifts)) if drifts else None
    out["drift_up"] = f"{sum(d > 0 for d in drifts)}/{len(drifts)}"
    out["frames"] = {p: sum(r["frames"][p] for r in rows) for p in PARTS}
    return out


def line(name: str, s: dict) -> str:
    def f(key):
        return "-" if s[key] is None else f"{s[key]:.3f}"
    drift = "-" if s["drift_percent"] is None else f"{s['drift_percent']:+.1f} %"
    frames = " / ".join(str(s["frames"][p]) for p in PARTS)
    return (f"{name}: ATE {f('ate_m')} m; with the true step lengths before the first map {f('true_before_map_m')}, "
            f"without a map {f('true_without_map_m')}, with one {f('true_with_map_m')}, everywhere "
            f"{f('true_all_m')}; target {f('target_m')}; drift {drift} per run ({s['drift_up']} starts up); "
            f"frames {frames}")


def run(opts: AccuracyOptions, clips: list[Path] = ()) -> dict:
    results = {}
    for seq, records, spec in bs.recorded(opts, clips):
        baseline = run_baseline(seq, spec.input_size).motions
        starts = {}
        for offset in (o for o in OFFSETS if o < len(records) - 2):
            m = measure_start(records, seq.ground_truth, offset, opts.t_max_diff)
            m["target_m"] = bs.reference_ate(baseline, seq.timestamps, seq.ground_truth, offset, opts.t_max_diff)
            starts[str(offset)] = m
        results[seq.name] = {"summary": summarise(starts), "starts": starts}
        typer.echo(line(seq.name, results[seq.name]["summary"]))
    return {**provenance(), "benchmark": "backend_scale", "offsets": list(OFFSETS), "clips": results}


app = bs.clip_tool("backend_scale", run, "Per clip: how much of the back end's ATE the step lengths of each kind of frame hold.")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
