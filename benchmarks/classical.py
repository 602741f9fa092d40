"""The classical baseline's command: OpenCV DIS flow -> essential matrix -> recoverPose, with mvo-run's outputs.

A thin command over `Odometry(motion=ClassicalMotion(...))` (the method is ``runtime/motion/classical.py``
and ``two_view.py``): mvo-run's input resolution (`runtime.run.inputs.open_input`), preprocessing, pose
chain, scale modes and tracking loop (`runtime.run.loop.track_frames`); its own header, a line of
statistics, and the evaluation: ATE after Sim(3) alignment, with every step rescaled to the ground truth's
(TartanVO), and the rotation errors. The baseline's steps have unit length: its ``network`` scale mode is
the ``unit`` one.

    python -m benchmarks.classical ../shared/data/kitti_seq1 --dataset kitti --output kitti_classical.txt
    python -m benchmarks.classical video.mp4 --intrinsics 500,500,320,240 --scale unit
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from mvoformer.runtime.backend import Backend
from mvoformer.runtime.datasets import DatasetKind
from mvoformer.runtime.dis_flow import DISParams, DISPreset
from mvoformer.runtime.errors import InputError, one_line_errors
from mvoformer.runtime.evaluation import EvaluationError, evaluate, format_table
from mvoformer.runtime.gt_steps import GroundTruthSteps, require_common_timestamps
from mvoformer.runtime.motion.classical import ClassicalMotion, ClassicalStats
from mvoformer.runtime.motion.two_view import ClassicalConfig, EssentialMethod
from mvoformer.runtime.odometry import Odometry, Pose
from mvoformer.runtime.pose_chain import ScaleMode
from mvoformer.runtime.run.inputs import RunInput, open_input
from mvoformer.runtime.run.loop import PoseLog, track_frames
from mvoformer.runtime.trajectory import Convention, OutputFormat, Trajectory, TrajectoryWriter

from benchmarks._common import provenance

METHOD = "classical: OpenCV DIS flow -> essential matrix (RANSAC family) -> recoverPose"


@dataclass(frozen=True, eq=False)
class ClassicalRun:
    """A tracked sequence: its poses (and raw motions) and the baseline's statistics."""

    poses: PoseLog
    stats: ClassicalStats


def run_classical(src: RunInput, scale: ScaleMode, input_size: tuple[int, int], dis: DISParams = DISParams(),
                  config: ClassicalConfig = ClassicalConfig(), t_max_diff: float = 0.01,
                  on_pose: Callable[[Pose], None] | None = None, backend: Backend = Backend.NONE) -> ClassicalRun:
    """Track a resolved input (`open_input`) with the baseline at ``input_size``; ``on_pose`` sees each
    pose as it comes. Scale mode ``gt`` takes each step's length from the ground truth as mvo-run does.
    ``backend``: the baseline's motions as they are (``none``, the baseline itself) or behind the same
    bundle adjustment as the network's (``ba``)."""
    if scale is ScaleMode.GT and src.ground_truth is None:
        raise InputError("scale mode 'gt' needs ground truth (--gt FILE, or a dataset folder that has it)")
    steps = GroundTruthSteps(src.ground_truth, t_max_diff) if scale is ScaleMode.GT else None
    motion = ClassicalMotion(input_size, dis, config)
    vo = Odometry(intrinsics=src.intrinsics, distortion=src.distortion, scale=scale, motion=motion, backend=backend)
    poses = PoseLog()
    t0, c0 = time.perf_counter(), time.process_time()
    for pose in track_frames(vo, src.frames, steps):
        poses.add(pose)
        if on_pose is not None:
            on_pose(pose)
    motion.stats.seconds, motion.stats.cpu_seconds = time.perf_counter() - t0, time.process_time() - c0
    motion.stats.skipped = src.frames.skipped
    if not len(poses):
        raise InputError(f"no decodable frames to track in {src.source}")
    return ClassicalRun(poses, motion.stats)


# ---------------------------------------------------------------------------------------------- CLI

app = typer.Typer(add_completion=False, pretty_exceptions_show_locals=False,
                  help="Classical monocular VO baseline (DIS flow + essential matrix) with the network's outputs.")


def parse_size(text: str) -> tuple[int, int]:
    """'480x640' -> (480, 640) (height x width)."""
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--input-size must look like 480x640 (height x width), got '{text}'") from None
    if h < 32 or w < 32:
        raise InputError(f"--input-size must be at least 32x32, got '{text}'")
    return h, w


def header_lines(scale: ScaleMode, config: ClassicalConfig, dis: DISParams, input_size: tuple[int, int],
                 backend: Backend = Backend.NONE) -> list[str]:
    unit = " (recoverPose gives unit-length steps)" if scale is not ScaleMode.GT and backend is Backend.NONE else ""
    return [f"method: {METHOD}",
            f"scale: {scale.value}{unit}",
            f"backend: {backend.value}",
            f"input: {input_size[0]}x{input_size[1]}, DIS {dis.preset}, grid {config.grid_step} px, "
            f"essential matrix {config.method.value} {config.ransac_threshold:g} px / {config.ransac_prob:g}",
            "poses: camera-to-world, x right, y down, z forward"]


def motion_summary(motions: np.ndarray) -> dict:
    """Mean translation norm and rotation angle (deg) per step of (N, 6) motions."""
    if len(motions) == 0:
        return {"mean_translation": 0.0, "mean_rotation_deg": 0.0}
    return {"mean_translation": float(np.mean(np.linalg.norm(motions[:, :3], axis=1))),
            "mean_rotation_deg": float(np.degrees(np.mean(np.linalg.norm(motions[:, 3:], axis=1))))}


def evaluation_report(trajectory: Trajectory, gt: Trajectory, t_max_diff: float) -> tuple[str, dict]:
    """ATE with Sim(3) alignment, and with every step rescaled to the GT motion norm (TartanVO), RPE,
    and the orientation error without any position alignment. A part that cannot be computed (an estimate
    that never moves cannot be Sim(3)-aligned) is reported as such instead of stopping the rest."""
    parts = {
        "sim3": ("ATE, Sim(3) alignment",
                 lambda: evaluate(trajectory, gt, align="sim3", t_max_diff=t_max_diff)),
        "tartanvo_scale": ("ATE, per-frame GT scale (TartanVO protocol), Sim(3) alignment",
                           lambda: evaluate(trajectory, gt, align="sim3", t_max_diff=t_max_diff,
                                            tartanvo_scale=True)),
    }
    lines, record = [], {}
    for key, (title, run) in parts.items():
        lines += ["", f"== {title} =="]
        try:
            record[key] = run()
            lines.append(format_table(record[key], "classical", "ground truth"))
        except EvaluationError as error:
            record[key] = {"error": str(error)}
            lines.append(f"not computed: {error}")
    lines.append("")
    # Rotations need no position alignment (the orientation error aligns the orientations themselves), so
    # these exist even for an estimate that never moves.
    try:
        unaligned = evaluate(trajectory, gt, align="none", t_max_diff=t_max_diff)
        rpe = unaligned["rpe"]
        record["rotation_per_frame_deg"] = rot = rpe["rot_deg"] if rpe else None
        orientation = record["orientation_deg"] = unaligned["rotation_deg"]
        if rot is not None:
            lines.append(f"rotation error per frame (RPE rot, 1 frame, deg): mean {rot['mean']:.4f}, "
                         f"rmse {rot['rmse']:.4f}, max {rot['max']:.4f}")
        lines.append(f"orientation error (orientations aligned, deg):    mean {orientation['mean']:.4f}, "
                     f"rmse {orientation['rmse']:.4f}, max {orientation['max']:.4f}")
    except EvaluationError as error:
        lines.append(f"rotation errors not computed: {error}")
    return "\n".join(lines), record


@app.command()
@one_line_errors
def main_command(
    input: str = typer.Argument(..., help="Video, image folder or glob; a dataset folder with --dataset."),
    intrinsics: Optional[str] = typer.Option(None, "--intrinsics", help="fx,fy,cx,cy in pixels of the input frames, "
                                             "or a calibration file 'fx fy cx cy [k1 k2 p1 p2 [k3]]'."),
    distortion: Optional[str] = typer.Option(None, "--distortion", help="k1,k2,p1,p2[,k3] (OpenCV radial-tangential)."),
    dataset: Optional[DatasetKind] = typer.Option(None, "--dataset", help="Read INPUT as a dataset sequence folder."),
    gt: Optional[Path] = typer.Option(None, "--gt", help="Ground-truth trajectory (TUM, KITTI, TartanAir, EuRoC csv)."),
    scale: ScaleMode = typer.Option(ScaleMode.NETWORK, "--scale", help="Step lengths: as estimated (unit), 1, or GT."),
    output: Path = typer.Option(Path("classical_trajectory.txt"), "--output", "-o", help="Trajectory file to write."),
    fmt: OutputFormat = typer.Option("tum", "--format", help="Trajectory file format."),
    start: int = typer.Option(0, "--start", help="First frame index."),
    stride: int = typer.Option(1, "--stride", help="Use every n-th frame."),
    max_frames: Optional[int] = typer.Option(None, "--max-frames", help="Stop after this many frames."),
    fps: Optional[float] = typer.Option(None, "--fps", help="Frame rate for folders whose names are not timestamps."),
    input_size: str = typer.Option("480x640", "--input-size", help="Preprocessed size HxW (the model's input)."),
    dis_preset: DISPreset = typer.Option(DISPreset.MEDIUM, "--dis-preset", help="OpenCV DIS preset."),
    grid_step: int = typer.Option(ClassicalConfig.grid_step, "--grid-step", help="Pixels between correspondences."),
    method: EssentialMethod = typer.Option(
        ClassicalConfig.method, "--method",
        help="msac: RANSAC sampling, MSAC score, LSQ polish; ransac: plain cv2.RANSAC."),
    min_parallax: float = typer.Option(
        ClassicalConfig.min_parallax, "--min-parallax",
        help="Median rotation-compensated flow (px) below which a pair has no translation."),
    t_max_diff: float = typer.Option(0.01, "--t-max-diff", help="Max timestamp difference to match GT (s)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write stats, evaluation and provenance as JSON."),
    backend: Backend = typer.Option(Backend.NONE, "--backend", help="none: the baseline's motions as they are; "
                                    "ba: behind mvo-run's bundle adjustment."),
) -> None:
    """Track INPUT, write the trajectory, and print ATE / RPE when ground truth is available."""
    src = open_input(input, dataset.value if dataset else None, intrinsics, distortion, gt, fps, start, stride,
                     max_frames)
    if src.ground_truth is not None:
        require_common_timestamps(src.ground_truth, src.planned_timestamps(), t_max_diff, src.ground_truth_source)
    size = parse_size(input_size)
    config = ClassicalConfig(grid_step=grid_step, method=method, min_parallax=min_parallax)
    dis = DISParams(preset=dis_preset.value)
    with ExitStack() as files:
        writer: list[TrajectoryWriter] = []  # opened at the first pose, once the frames and intrinsics are known good

        def write(pose: Pose) -> None:
            if not writer:
                header = header_lines(scale, config, dis, size, backend)
                writer.append(files.enter_context(TrajectoryWriter(output, fmt.value, header, Convention.CAMERA.value)))
            writer[0].write(pose.matrix, pose.timestamp)

        run = run_classical(src, scale, size, dis, config, t_max_diff, on_pose=write, backend=backend)
    trajectory, motions, stats = run.poses.trajectory(), run.poses.motion_array(), run.stats
    s = stats.summary()
    reasons = ", ".join(f"{r} {n}" for r, n in s["degenerate_by_reason"].items()) or "none"
    typer.echo(f"classical VO:  {s['frames']} frames, {s['pairs']} pairs, {s['degenerate']} degenerate ({reasons}), "
               f"{s['mean_inliers']:.0f} inliers / {s['mean_points']:.0f} points per pair, "
               f"{s['ms_per_frame']:.1f} ms per frame ({s['cpu_ms_per_frame']:.1f} ms CPU)")
    m = motion_summary(motions)
    typer.echo(f"raw motions:   mean |t| {m['mean_translation']:.4f} per step (before the scale mode), "
               f"mean rotation {m['mean_rotation_deg']:.4f} deg per step")
    typer.echo(f"trajectory:    {output} ({fmt.value}, scale {scale.value})")
    record = {"method": METHOD, "input": str(input), "scale": scale.value, "backend": backend.value,
              "config": asdict(config),
              "dis": dis.to_manifest(), "input_size": list(size), "stats": s, "motions": m,
              "provenance": provenance()}
    if src.ground_truth is not None:
        text, record["evaluation"] = evaluation_report(trajectory, src.ground_truth, t_max_diff)
        typer.echo(text)
    if json_out is not None:
        json_out.write_text(json.dumps(record, indent=2) + "\n")
        typer.echo(f"results:       {json_out}")


def main() -> None:
    app()


if __name__ == "__main__":
    sys.exit(main())
