"""What the back end's own tracks can say about the trajectory: estimator or measurements?

The back end's ATE without ground-truth scale has a gap to the issue's target on some clips (kitti_seq1,
the KITTI turns). This tool separates the two things that could cause it. Per clip it replays the default
back end over the recorded pipeline (as `backend_sensitivity` does) while logging every live track's
position in every frame, then adjusts *all* frames and *all* those observations in one bundle adjustment
started at the ground-truth poses (GTSAM: Huber-robust reprojection factors at the back end's sigma, the
gauge as the back end's: the first pose and the first step's length fixed; no network priors). Where that
batch, with every measurement and a perfect start, lands no closer to the truth than the back end does, the
estimator is not what limits it: the measurements do not carry the scale to that precision. Per clip it
prints the back end's ATE (Sim(3), no ground-truth scale), the batch's, and the target (the classical
baseline with ground-truth step lengths), and the step lengths' spread over the clip (tenths of the
batch's steps against the truth's, max / min). The JSON record goes to
benchmarks/results/backend_bound_<date>.json.

    python -m benchmarks.backend_bound
    python -m benchmarks.backend_bound --clip ~/data/kitti01_0000-0050 --skip-shared --synthetic-sequences 0
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import gtsam
import numpy as np
import typer

from mvoformer.runtime.backend.stage import BackendConfig, BundleAdjustment
from mvoformer.runtime.backend.tracks import REFERENCE_WIDTH
from mvoformer.runtime.evaluation.association import match_timestamps
from mvoformer.runtime.stage import FrameRecord
from mvoformer.runtime.trajectory import Trajectory

from benchmarks import backend_sensitivity as bs
from benchmarks._accuracy_methods import MethodRun, run_baseline, score
from benchmarks._common import provenance
from benchmarks.accuracy import AccuracyOptions

POINT_KEY = 1 << 32


class TrackLog(BundleAdjustment):
    """The default back end, also logging each live track's position after every frame: track id ->
    [(frame, (2,) xy), ...] in frame order."""

    def reset(self) -> None:
        super().reset()
        self.observations: dict[int, list[tuple[int, np.ndarray]]] = {}

    def push(self, record: FrameRecord):
        final = super().push(record)  # the first frame's push resets the stage, so the log starts here
        for i, xy in zip(self.tracks.ids.tolist(), self.tracks.xy):
            self.observations.setdefault(i, []).append((record.index, xy.copy()))
        return final


@dataclass(frozen=True)
class BatchConfig:
    sigma_px: float = 0.5  # at 320 px width, as the back end's window (`WindowConfig.sigma_px`)
    huber: float = 1.5  # in sigmas
    iterations: int = 30
    min_views: int = 2  # observations a track needs to become a landmark


def batch_adjust(observations: dict, start: np.ndarray, k: np.ndarray, width: int,
                 config: BatchConfig = BatchConfig()) -> tuple[np.ndarray, int]:
    """Every frame's pose (N, 4, 4) camera-to-world and every track in one bundle adjustment from ``start``
    (N, 4, 4); the first pose and the distance to the second held (the back end's gauge). Landmarks are
    triangulated from ``start`` (GTSAM, DLT), those behind a camera that saw them left out.
    Returns (poses, landmarks used)."""
    cal = gtsam.Cal3_S2(k[0, 0], k[1, 1], 0.0, k[0, 2], k[1, 2])
    sigma = config.sigma_px * width / REFERENCE_WIDTH
    noise = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(config.huber),
                                           gtsam.noiseModel.Isotropic.Sigma(2, sigma))
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    poses = [gtsam.Pose3(p) for p in start]
    for f, pose in enumerate(poses):
        values.insert(f, pose)
    landmarks = 0
    for i, seen in observations.items():
        if len(seen) < config.min_views:
            continue
        frames = [f for f, _ in seen]
        try:
            point = gtsam.triangulatePoint3([poses[f] for f in frames], cal, [xy for _, xy in seen], 1e-9, False)
        except RuntimeError:  # GTSAM's cheirality / degeneracy exceptions: a track no pose pair explains
            continue
        if not np.all(np.isfinite(point)):
            continue
        values.insert(POINT_KEY + i, point)
        for f, xy in seen:
            graph.add(gtsam.GenericProjectionFactorCal3_S2(xy, noise, f, POINT_KEY + i, cal))
        landmarks += 1
    graph.add(gtsam.PriorFactorPose3(0, poses[0], gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)))
    d01 = float(np.linalg.norm(start[1][:3, 3] - start[0][:3, 3]))
    graph.add(gtsam.RangeFactorPose3(0, 1, d01, gtsam.noiseModel.Isotropic.Sigma(1, max(1e-4 * d01, 1e-9))))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(config.iterations)
    result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    return np.stack([result.atPose3(f).matrix() for f in range(len(poses))]), landmarks


def ground_truth_per_frame(gt: Trajectory, timestamps: np.ndarray, t_max_diff: float) -> np.ndarray | None:
    """(N, 4, 4) the ground truth's pose nearest each frame, or None where a frame has none within
    ``t_max_diff`` (the batch must start every frame at the truth)."""
    frames, matched = match_timestamps(np.asarray(timestamps), gt.timestamps, t_max_diff)
    if frames.size != len(timestamps):
        return None
    return np.asarray(gt.poses)[matched]


def step_spread(poses: np.ndarray, truth: np.ndarray, parts: int = 10) -> float:
    """max / min over ``parts`` stretches of the clip of (their steps' length / the truth's): how far the
    scale wanders (1: not at all)."""
    est = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    ref = np.linalg.norm(np.diff(truth[:, :3, 3], axis=0), axis=1)
    ratios = [e.sum() / r.sum() for e, r in zip(np.array_split(est, parts), np.array_split(ref, parts))
              if r.sum() > 0]
    return float(max(ratios) / min(ratios))


def measure(records: list[FrameRecord], gt: Trajectory, timestamps: np.ndarray, t_max_diff: float,
            config: BackendConfig = BackendConfig()) -> dict:
    """One clip: the back end's ATE and the batch's from the truth over the same tracks."""
    stage = TrackLog(config)
    replayed = bs.replay(records, config, 0, stage)
    out = {"backend_ate_m": score(replayed, gt, t_max_diff)[0]["ate_sim3_m"], "batch_ate_m": None,
           "batch_spread": None, "landmarks": 0, "frames": len(records)}
    truth = ground_truth_per_frame(gt, timestamps, t_max_diff)
    if truth is None:
        out["why"] = "not every frame has a ground-truth pose within t_max_diff"
        return out
    first = records[0]
    k = (first.pixel_intrinsics or first.intrinsics).matrix()  # the camera the back end's tracks are in
    poses, out["landmarks"] = batch_adjust(stage.observations, truth, k, first.image.shape[-1])
    run = MethodRun(Trajectory(poses, np.asarray(timestamps), "camera"), np.zeros((0, 6)), 1.0)
    out["batch_ate_m"] = score(run, gt, t_max_diff)[0]["ate_sim3_m"]
    out["batch_spread"] = step_spread(poses, truth)
    return out


def line(name: str, m: dict) -> str:
    def f(v):
        return "-" if v is None else f"{v:.3f}"
    spread = "" if m["batch_spread"] is None else f" (steps x{m['batch_spread']:.3f})"
    why = f" [{m['why']}]" if m.get("why") else ""
    return (f"{name}: back end {f(m['backend_ate_m'])} m, batch from the truth {f(m['batch_ate_m'])} m"
            f"{spread}, target {f(m.get('target_m'))} m, {m['landmarks']} landmarks{why}")


def run(opts: AccuracyOptions, clips: list[Path] = ()) -> dict:
    results = {}
    for seq, records, spec in bs.recorded(opts, clips):
        m = measure(records, seq.ground_truth, seq.timestamps, opts.t_max_diff)
        m["target_m"] = bs.reference_ate(run_baseline(seq, spec.input_size).motions, seq.timestamps,
                                         seq.ground_truth, 0, opts.t_max_diff)
        results[seq.name] = m
        typer.echo(line(seq.name, m))
    return {**provenance(), "benchmark": "backend_bound", "batch": dataclasses.asdict(BatchConfig()),
            "clips": results}


app = bs.clip_tool("backend_bound", run, "Per clip: the back end's ATE against a batch adjustment of its own tracks started at the truth.")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
