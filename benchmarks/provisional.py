"""The newest pose at no latency: `Odometry.latest` (the stage's ``peek``) against the final poses.

Behind the back end a frame's pose is final up to ``max_latency`` frames after it arrived (the window may
still move it), but a control loop or a live view needs a pose for each frame at once. `Odometry.latest()`
gives the newest frame's pose as the window stands then: its PnP pose on the current landmarks, chained from
the last final pose. This tool runs the pipeline once per clip (as `backend_sensitivity` does), replays the
default back end, takes that provisional pose after every frame, and prints per clip: the ATE (Sim(3), no
ground-truth scale) of the provisional trajectory (each frame's pose as it was when the frame arrived), of
the final one and of the network's motions chained (``--backend none``, the other pose to be had at once),
their rotation errors per frame (RPE), how far a frame's provisional position
lies from its final one (median and p90, in mean steps of the final trajectory), and the median cost of one
``latest`` (peek and chain). The JSON record goes to benchmarks/results/provisional_<date>.json.

    python -m benchmarks.provisional
    python -m benchmarks.provisional --clip ~/data/kitti01_0000-0050 --synthetic-sequences 2
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import typer

from mvoformer.runtime.backend.stage import BackendConfig, BundleAdjustment
from mvoformer.runtime.odometry import provisional
from mvoformer.runtime.pose_chain import PoseChain, ScaleMode
from mvoformer.runtime.stage import FrameRecord
from mvoformer.runtime.trajectory import Trajectory

from benchmarks import backend_sensitivity as bs
from benchmarks._accuracy_methods import MethodRun, score
from benchmarks._common import provenance
from benchmarks.accuracy import AccuracyOptions


def provisional_and_final(records: list[FrameRecord]) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """The default back end over ``records`` -> provisional poses (N, 4, 4) (the newest pose after each
    frame, as `Odometry.latest` has it), final poses (N, 4, 4), and the seconds of each provisional call."""
    newest, seconds = [], []

    def take_newest(stage: BundleAdjustment, chain: PoseChain) -> None:
        t0 = time.perf_counter()
        found = provisional(stage, chain)
        seconds.append(time.perf_counter() - t0)
        newest.append(chain.pose if found is None else found[1])

    final = bs.replay(records, BackendConfig(), after_push=take_newest).trajectory.poses
    return np.stack(newest), final, seconds


def measure(records: list[FrameRecord], gt: Trajectory, t_max_diff: float) -> dict:
    newest, final, seconds = provisional_and_final(records)
    stamps = np.array([r.timestamp for r in records])
    chain = PoseChain(ScaleMode.NETWORK)  # the network's motions chained (--backend none): also at no latency
    raw = np.stack([chain.pose] + [chain.step(r.pair.motion) for r in records[1:]])
    out = {}
    for name, poses in (("provisional", newest), ("final", final), ("raw", raw)):
        values = score(MethodRun(Trajectory(poses, stamps, "camera"), np.zeros((0, 6)), 1.0), gt, t_max_diff)[0]
        out[name] = {k: values[k] for k in ("ate_sim3_m", "rpe_rot_deg")}
    step = float(np.mean(np.linalg.norm(np.diff(final[:, :3, 3], axis=0), axis=1)))
    apart = np.linalg.norm(newest[:, :3, 3] - final[:, :3, 3], axis=1) / max(step, 1e-12)
    out["apart_steps"] = {"median": float(np.median(apart)), "p90": float(np.percentile(apart, 90))}
    out["latest_ms"] = {"median": 1e3 * float(np.median(seconds)), "max": 1e3 * float(np.max(seconds))}
    return out


def line(name: str, m: dict) -> str:
    p, f, r = m["provisional"], m["final"], m["raw"]
    return (f"{name}: ATE provisional {p['ate_sim3_m']:.4g} m, final {f['ate_sim3_m']:.4g} m, raw "
            f"{r['ate_sim3_m']:.4g} m; rotation {p['rpe_rot_deg']:.3g} / {f['rpe_rot_deg']:.3g} / "
            f"{r['rpe_rot_deg']:.3g} deg/frame; apart {m['apart_steps']['median']:.2f} "
            f"steps (p90 {m['apart_steps']['p90']:.2f}); latest {m['latest_ms']['median']:.2f} ms "
            f"(max {m['latest_ms']['max']:.2f})")


def run(opts: AccuracyOptions, clips: list[Path] = ()) -> dict:
    results = {}
    for seq, records, _ in bs.recorded(opts, clips):
        results[seq.name] = measure(records, seq.ground_truth, opts.t_max_diff)
        typer.echo(line(seq.name, results[seq.name]))
    return {**provenance(), "benchmark": "provisional", "clips": results}


app = bs.clip_tool("provisional", run, "Per clip: the ATE of the newest pose taken at once (Odometry.latest) against the final poses'.")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
