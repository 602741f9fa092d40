"""The methods of the accuracy benchmark on one decoded sequence, and their scores.

network:      `runtime.odometry.Odometry` with the model directory, ``--scale network`` (translation as
              predicted), ``--backend none``: the network's motions chained as the official code does.
network_ba:   the same with the geometric back end (``--backend ba``, the default of mvo-run).
classical:    the same `Odometry` with the classical motion source (`runtime.motion.classical.ClassicalMotion`:
              DIS flow -> essential matrix -> recoverPose) at the model's input size, so both see the same
              preprocessed pixels; its steps have unit length. ``--backend none``.
classical_ba: the classical motions behind the same back end.

All go through the runtime's one tracking loop (`runtime.run.loop.track_frames`).

Scores (`score`), each computed on its own so that one that cannot be (a Sim(3) alignment of an estimate
that never moves, no RPE pair) is reported with its reason while the others still are:

    ate_sim3_m         ATE RMSE after Umeyama Sim(3) alignment (evo_ape -as), m
    ate_gt_scale_m     the same after every estimated step is rescaled to the GT step length (TartanVO /
                       MVOFormer Tester protocol), m
    rpe_rot_deg        mean RPE rotation over consecutive frames (delta 1 frame, no alignment), deg
    mean_translation   mean |t| of the raw estimated motions per frame (network scale; the classical
                       baseline's steps are 1, or 0 where it found no parallax)
    mean_rotation_deg  mean rotation angle of the raw estimated motions per frame, deg
    fps                frames / seconds of the tracking loop (frames decoded beforehand, model loading excluded)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from mvoformer.runtime.backend import Backend
from mvoformer.runtime.evaluation import EvaluationError, evaluate
from mvoformer.runtime.frames import Frame
from mvoformer.runtime.model_dir import ModelSpec
from mvoformer.runtime.motion.classical import ClassicalMotion
from mvoformer.runtime.odometry import Odometry
from mvoformer.runtime.pose_chain import ScaleMode
from mvoformer.runtime.run.loop import PoseLog, track_frames
from mvoformer.runtime.stage import TrajectoryStage
from mvoformer.runtime.trajectory import Trajectory

from benchmarks._accuracy_sequences import EvalSequence
from benchmarks.classical import motion_summary

METHODS = ("network", "network_ba", "classical", "classical_ba")
SOURCE_BACKEND = {"network": ("network", Backend.NONE), "network_ba": ("network", Backend.BA),
                  "classical": ("classical", Backend.NONE), "classical_ba": ("classical", Backend.BA)}
METRICS = ("ate_sim3_m", "ate_gt_scale_m", "rpe_rot_deg", "mean_translation", "mean_rotation_deg", "fps")


@dataclass(frozen=True, eq=False)
class MethodRun:
    """One method on one sequence: trajectory (N poses, camera convention, the frames' timestamps), raw
    motions (N - 1, 6) NED [t, rotvec] before any scale mode, seconds of the tracking loop, details for JSON."""

    trajectory: Trajectory
    motions: np.ndarray
    seconds: float
    details: dict = field(default_factory=dict)


def track_all(vo: Odometry, seq: EvalSequence) -> tuple[Trajectory, np.ndarray, float]:
    """Every frame of ``seq`` through the tracking loop, which alone is timed (the frames are decoded)."""
    frames = (Frame(i, float(stamp), image, f"frame {i}") for i, (image, stamp) in
              enumerate(zip(seq.frames, seq.timestamps)))
    poses = PoseLog()
    t0 = time.perf_counter()
    for pose in track_frames(vo, frames):
        poses.add(pose)
    seconds = time.perf_counter() - t0
    return poses.trajectory(), poses.motion_array(), seconds


def _backend_details(vo: Odometry) -> dict:
    stats = getattr(vo.stage, "stats", None)
    return {"backend": vo.stage.describe(), **({"backend_stats": dict(stats)} if stats else {})}


def run_network(seq: EvalSequence, spec: ModelSpec, device: str, threads: int,
                backend: Backend | TrajectoryStage = Backend.NONE) -> MethodRun:
    vo = Odometry(spec, intrinsics=seq.intrinsics, distortion=seq.distortion, device=device, threads=threads,
                  scale=ScaleMode.NETWORK, backend=backend)
    trajectory, motions, seconds = track_all(vo, seq)
    return MethodRun(trajectory, motions, seconds, {"providers": vo.providers, **_backend_details(vo),
                                                     "stage_ms_per_call": vo.times.ms_per_call()})


def run_baseline(seq: EvalSequence, input_size: tuple[int, int], backend: Backend = Backend.NONE) -> MethodRun:
    source = ClassicalMotion(input_size)
    vo = Odometry(intrinsics=seq.classical_intrinsics, distortion=seq.distortion, scale=ScaleMode.NETWORK,
                  motion=source, backend=backend)
    trajectory, motions, seconds = track_all(vo, seq)
    source.stats.seconds = source.stats.cpu_seconds = seconds  # summary() reads them; only wall time is measured
    s = source.stats.summary()
    keep = ("pairs", "degenerate", "degenerate_by_reason", "mean_points", "mean_inliers")
    return MethodRun(trajectory, motions, seconds, {**{k: s[k] for k in keep if k in s}, **_backend_details(vo),
                                                     "stage_ms_per_call": vo.times.ms_per_call()})


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split()) or "(no message)"
    return text if isinstance(error, (EvaluationError, ValueError)) else f"{type(error).__name__}: {text}"


def _finite(value) -> float:
    if value is None or not np.isfinite(value):
        raise EvaluationError(f"not a finite number ({value})")
    return float(value)


def score(run: MethodRun, gt: Trajectory, t_max_diff: float) -> tuple[dict, dict, dict]:
    """(values, errors, details): values[metric] is a float or None, errors[metric] the one-line reason
    where it is None, details the evaluations' summaries (alignment scale, ATE statistics, RPE)."""
    values: dict = {m: None for m in METRICS}
    errors: dict = {}
    details: dict = {}

    def ate(tartanvo: bool, key: str) -> float:
        s = evaluate(run.trajectory, gt, align="sim3", t_max_diff=t_max_diff, tartanvo_scale=tartanvo)
        details[key] = {"matched": s["matched"], "scale": s["alignment"]["scale"], "ate": s["ate"],
                        "warnings": s["warnings"]}
        return s["ate"]["rmse"]

    def rpe_rot() -> float:
        s = evaluate(run.trajectory, gt, align="none", t_max_diff=t_max_diff)
        if s["rpe"] is None:
            raise EvaluationError("; ".join(s["warnings"]) or "no RPE pairs")
        details["rpe"] = {"matched": s["matched"], **s["rpe"]}
        return s["rpe"]["rot_deg"]["mean"]

    def motion(key: str) -> float:
        if len(run.motions) == 0:
            raise EvaluationError("no frame pair was tracked")
        return motion_summary(run.motions)[key]

    def fps() -> float:
        if run.seconds <= 0:
            raise EvaluationError("no time measured")
        return len(run.trajectory) / run.seconds

    parts = {"ate_sim3_m": lambda: ate(False, "sim3"), "ate_gt_scale_m": lambda: ate(True, "gt_scale"),
             "rpe_rot_deg": rpe_rot, "mean_translation": lambda: motion("mean_translation"),
             "mean_rotation_deg": lambda: motion("mean_rotation_deg"), "fps": fps}
    for metric, compute in parts.items():
        # Any failure of one score (degenerate alignment, no matched poses, a bug surfacing on odd data)
        # becomes that cell's footnote: the table is the product, one bad cell must not cost the others.
        try:
            values[metric] = _finite(compute())
        except Exception as error:  # noqa: BLE001 - reported, see above
            errors[metric] = _one_line(error)
    return values, errors, details


def run_and_score(method: str, seq: EvalSequence, spec: ModelSpec, device: str, threads: int,
                  t_max_diff: float) -> dict:
    """One method on one sequence -> its JSON record; a method that fails to run gets every metric None
    with that reason (never an exception)."""
    t0 = time.perf_counter()
    try:
        source, backend = SOURCE_BACKEND[method]
        run = run_network(seq, spec, device, threads, backend) if source == "network" else \
            run_baseline(seq, spec.input_size, backend)
    except Exception as error:  # noqa: BLE001 - a failed method is a row of n/a, not a failed benchmark
        reason = _one_line(error)
        return {"metrics": {m: None for m in METRICS}, "errors": {m: reason for m in METRICS}, "error": reason,
                "seconds": time.perf_counter() - t0}
    values, errors, details = score(run, seq.ground_truth, t_max_diff)
    return {"metrics": values, "errors": errors, "error": None, "frames": len(run.trajectory),
            "track_seconds": run.seconds, "seconds": time.perf_counter() - t0, "evaluation": details,
            "run": run.details}
