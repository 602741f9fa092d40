"""mvo-run INPUT: the camera trajectory of a video, an image folder, a glob or a dataset sequence.

Examples:
  mvo-run drive.mp4 --intrinsics 718.9,718.9,607.2,185.2          # -> ./drive_traj.txt (TUM, camera convention)
  mvo-run 'frames/*.png' --intrinsics 500,500,320,240 --fps 30 --format kitti -o out.txt
  mvo-run kitti/00 --dataset kitti --gt poses/00.txt --scale gt --plot 00.png   # GT scale, ATE printed
"""

from __future__ import annotations

from contextlib import ExitStack
from enum import Enum
from itertools import chain
from pathlib import Path
from typing import Optional

import typer

from mvoformer.cli._errors import describe, fail, one_line_errors
from mvoformer.runtime.datasets.sequence import DatasetKind
from mvoformer.runtime.pose_chain import ScaleMode
from mvoformer.runtime.preprocess import ResizePolicy
from mvoformer.runtime.providers import Device
from mvoformer.runtime.trajectory import TrajectoryFormat

INTERRUPTED_EXIT_CODE = 130  # 128 + SIGINT, as a shell reports a Ctrl-C

OutputFormat = Enum("OutputFormat", {f.name: f.value for f in TrajectoryFormat if f is not TrajectoryFormat.EUROC},
                    type=str)  # EuRoC csv is read-only

app = typer.Typer(add_completion=False, pretty_exceptions_show_locals=False,
                  help="Monocular visual odometry with MVOFormer on onnxruntime: frames in, camera trajectory out.")


@app.command()
@one_line_errors
def run(
    input: str = typer.Argument(..., help="Video file, image folder or glob ('frames/*.png'); a dataset folder "
                                "with --dataset."),
    intrinsics: Optional[str] = typer.Option(
        None, "--intrinsics", help="fx,fy,cx,cy in pixels of the input frames, or a calibration file "
        "'fx fy cx cy [k1 k2 p1 p2 [k3]]' (optional with --dataset)."),
    model: Optional[Path] = typer.Option(None, "--model", help="Model directory from mvo-export "
                                         "(default: the bundled model)."),
    dataset: Optional[DatasetKind] = typer.Option(
        None, "--dataset", help="INPUT is a dataset sequence: intrinsics, distortion, timestamps, GT from it."),
    distortion: Optional[str] = typer.Option(None, "--distortion", help="k1,k2,p1,p2[,k3] (OpenCV radial-tangential)."),
    stride: int = typer.Option(1, "--stride", help="Use every n-th frame."),
    start: int = typer.Option(0, "--start", help="Index of the first frame used."),
    max_frames: Optional[int] = typer.Option(None, "--max-frames", help="Stop after this many frames."),
    fps: Optional[float] = typer.Option(
        None, "--fps", help="Timestamps = index / fps (image names that are not timestamps; overrides a video's)."),
    output: Optional[Path] = typer.Option(
        None, "--output", "-o", help="Trajectory file (default: ./<input name>_traj.txt, overwritten)."),
    fmt: OutputFormat = typer.Option("tum", "--format", help="Trajectory format (tartanair is written in NED)."),
    motions: Optional[Path] = typer.Option(
        None, "--motions", help="Also write the raw motion of every pair: 'tx ty tz rx ry rz' (NED, after pose_std)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Top-down PNG of the trajectory (aligned onto the GT "
                                        "when there is one)."),
    device: Device = typer.Option(Device.AUTO, "--device", help="onnxruntime execution provider (falls back to cpu)."),
    threads: Optional[int] = typer.Option(None, "--threads", help="CPU threads per graph (default: onnxruntime's)."),
    gt: Optional[Path] = typer.Option(None, "--gt", help="Ground truth (TUM, KITTI, TartanAir, EuRoC csv; with "
                                      "--dataset: that dataset's GT file): evaluated at the end."),
    scale: ScaleMode = typer.Option(ScaleMode.NETWORK, "--scale", help="Step lengths: as predicted, 1, or the GT "
                                    "motion norm of each pair (needs GT)."),
    t_max_diff: float = typer.Option(0.01, "--t-max-diff", help="Max timestamp difference to match GT poses (s)."),
    resize: ResizePolicy = typer.Option(ResizePolicy.COVER, "--resize", help="cover: scale to cover the model "
                                        "input, centre-crop; official: upscale only (the official CropCenter)."),
) -> None:
    """Track INPUT and write its trajectory, one pose per line as it is computed (Ctrl-C keeps them all)."""
    from mvoformer.runtime.gt_steps import GroundTruthSteps
    from mvoformer.runtime.run_loop import open_odometry, track_stream
    from mvoformer.runtime.run_outputs import MotionWriter, check_outputs, default_output
    from mvoformer.runtime.run_report import Progress, format_summary, warnings_to_stderr
    from mvoformer.runtime.trajectory import TrajectoryWriter

    with warnings_to_stderr() as warnings:
        # Everything that can be wrong is found before any network work.
        src = _checked_input(input, dataset, intrinsics, distortion, gt, fps, start, stride, max_frames, threads,
                             scale, t_max_diff)
        output = output or default_output(input)
        check_outputs({"--output": output, "--motions": motions, "--plot": plot}, input)
        spec = _model_spec(model)
        first, frames = _first_frame(src)

        vo = open_odometry(spec, intrinsics=src.intrinsics.as_tuple(), distortion=src.distortion,
                           device=device, threads=threads, scale=scale, resize=resize)
        header = _header(src, spec, first.image.shape[:2], fmt, scale, resize)
        steps = GroundTruthSteps(src.ground_truth, t_max_diff) if scale is ScaleMode.GT else None
        warnings.progress = progress = Progress(len(src.frames))
        with ExitStack() as files:  # every pose reaches its file as it is computed
            trajectory = files.enter_context(TrajectoryWriter(output, fmt.value, header, "camera"))
            motion_file = files.enter_context(MotionWriter(motions, header)) if motions is not None else None
            result = track_stream(vo, chain([first], frames), trajectory, motion_file, steps, progress,
                                  keep_poses=src.ground_truth is not None or plot is not None)
        result.skipped = src.frames.skipped

        typer.echo(f"providers:     {', '.join(vo.providers)}")
        typer.echo(format_summary(result, vo.times.seconds, vo.times.calls, trajectory=str(output),
                                  motions=None if motions is None else str(motions),
                                  gt_unmatched=steps.unmatched if steps else 0, t_max_diff=t_max_diff))
        if result.frames >= 2 and (src.ground_truth is not None or plot is not None):
            _evaluate_and_plot(result, src.ground_truth, src.ground_truth_source, str(output), plot, t_max_diff)
    _exit_status(result, input)


def _checked_input(input, dataset, intrinsics, distortion, gt, fps, start, stride, max_frames, threads, scale,
                   t_max_diff):
    """The frames, calibration and ground truth, with every option that concerns them checked."""
    from mvoformer.runtime.gt_steps import require_common_timestamps
    from mvoformer.runtime.preprocess import InputError
    from mvoformer.runtime.run_inputs import open_input

    if threads is not None and threads < 1:
        raise InputError(f"--threads must be at least 1, got {threads}")
    src = open_input(input, dataset.value if dataset else None, intrinsics, distortion, gt, fps, start, stride,
                     max_frames)
    if scale is ScaleMode.GT and src.ground_truth is None:
        raise InputError("--scale gt needs ground truth: --gt FILE, or a --dataset folder that has it")
    if src.ground_truth is not None:
        require_common_timestamps(src.ground_truth, src.planned_timestamps(), t_max_diff, src.ground_truth_source)
    return src


def _first_frame(src):
    """The first decodable frame (its size checks the intrinsics) and the iterator that goes on after it."""
    from mvoformer.runtime.preprocess import InputError, check_intrinsics

    frames = iter(src.frames)
    first = next(frames, None)  # a video with no decodable frame raises its own InputError here
    if first is None:
        raise InputError(f"no frame of {src.source} decodes")
    height, width = first.image.shape[:2]
    check_intrinsics(src.intrinsics, width, height)
    return first, frames


def _header(src, spec, frame_size, fmt, scale, resize) -> list[str]:
    from mvoformer.runtime.run_outputs import run_header

    return run_header(source=src.source, kind=src.kind, clock=src.clock, frame_size=frame_size,
                      model_path=str(spec.path), configuration=spec.configuration.value,
                      flow_source=spec.flow_source.value, model_size=spec.input_size,
                      intrinsics=src.intrinsics.as_tuple(), distortion=src.distortion, resize=resize.value,
                      scale=scale.value, fmt=fmt.value, convention="ned" if fmt.value == "tartanair" else "camera",
                      start=src.frames.start, stride=src.frames.stride, gt_source=src.ground_truth_source)


def _exit_status(result, input: str) -> None:
    """After the summary: an error line (exit 2) for an error mid-stream or too few frames, 130 for Ctrl-C."""
    if result.error is not None:
        fail(describe(result.error))
    if result.interrupted:
        typer.echo("interrupted: every pose computed so far is in the files above", err=True)
        raise typer.Exit(INTERRUPTED_EXIT_CODE)
    if result.frames < 2:
        fail(f"fewer than two frames of {input} decode: no motion to estimate (the trajectory holds "
             f"{result.frames} pose)")


def _model_spec(model: Optional[Path]):
    """The model directory, checked (graphs present, sha256 as listed) before any frame is decoded."""
    from mvoformer.runtime.model_dir import DEFAULT_MODEL_DIR, ModelError, load_model_dir

    if model is None and not DEFAULT_MODEL_DIR.is_dir():
        raise ModelError(f"no --model given and the bundled default model is not installed ({DEFAULT_MODEL_DIR}): "
                         "pass --model DIR (a folder made by mvo-export)")
    return load_model_dir(model)


def _evaluate_and_plot(result, gt, gt_name: Optional[str], est_name: str, plot: Optional[Path],
                       t_max_diff: float) -> None:
    """With ground truth: the evaluation table (ATE after Sim(3) alignment, RPE, ...); then the plot."""
    import numpy as np

    from mvoformer.runtime.evaluation import EvaluationConfig, EvaluationError, compare, format_table
    from mvoformer.runtime.trajectory import Trajectory

    est = Trajectory(np.stack(result.poses), np.array(result.timestamps), "camera")
    comparison = summary = None
    if gt is not None:
        try:
            comparison = compare(est, gt, EvaluationConfig(t_max_diff=t_max_diff))
        except EvaluationError as error:
            typer.echo(f"evaluation:    not computed: {error}")
        else:
            s = summary = comparison.summary()
            typer.echo(f"evaluation:    ATE rmse {s['ate']['rmse']:.4f} m after Sim(3) alignment "
                       f"(scale {s['alignment']['scale']:.4f}), {s['matched']} poses matched to {gt_name}")
            typer.echo("\n" + format_table(s, est_name, gt_name or "ground truth"))
    if plot is not None:
        from mvoformer.runtime.evaluation.plot import plot_trajectories

        if comparison is not None:
            title = f"ATE rmse {summary['ate']['rmse']:.4f} m (sim3, {len(comparison.ate)} poses)"
            plot_trajectories(plot, comparison.gt.positions, [(Path(est_name).name, comparison.est_aligned.positions)],
                              title=title)
        else:
            plot_trajectories(plot, None, [(Path(est_name).name, est.positions)],
                              title=f"{Path(est_name).name} ({len(est)} poses)")
        typer.echo(f"plot:          {plot}")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
