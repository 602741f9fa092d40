"""mvo-run INPUT: the camera trajectory of a video, an image folder, a glob or a dataset sequence.

Examples:
  mvo-run drive.mp4 --intrinsics 718.9,718.9,607.2,185.2          # -> ./drive_traj.txt (TUM, camera convention)
  mvo-run 'frames/*.png' --intrinsics 500,500,320,240 --fps 30 --format kitti -o out.txt
  mvo-run kitti/00 --dataset kitti --gt poses/00.txt --scale gt --plot 00.png   # GT scale, ATE printed
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Optional

import typer

from mvoformer.cli.common import VERSION_OPTION, Command, command_app, run_app
from mvoformer.cli.run_options import (DEVICE_OPTION, FORMAT_OPTION, SCALE_OPTION, START_OPTION, STRIDE_OPTION,
                                       T_MAX_DIFF_OPTION)
from mvoformer.runtime.backend import Backend
from mvoformer.runtime.datasets.sequence import DatasetKind
from mvoformer.runtime.errors import describe, fail, one_line_errors
from mvoformer.runtime.output_paths import STDOUT
from mvoformer.runtime.pose_chain import ScaleMode
from mvoformer.runtime.preprocess import ResizePolicy
from mvoformer.runtime.providers import Device
from mvoformer.runtime.run.options import RunOptions
from mvoformer.runtime.trajectory import OutputFormat

INTERRUPTED_EXIT_CODE = 130  # 128 + SIGINT, as a shell reports a Ctrl-C
BROKEN_PIPE_EXIT_CODE = 141  # 128 + SIGPIPE, as a shell reports a writer whose reader ended

app = command_app("Monocular visual odometry with MVOFormer on onnxruntime: frames in, camera trajectory out.")


@app.command(cls=Command, name="mvo-run")
@one_line_errors
def run(
    input: str = typer.Argument(..., help="Video file, image folder or glob ('frames/*.png'); a dataset folder "
                                "with --dataset; a live camera (0, /dev/video0) or stream (rtsp://..., http://...)."),
    intrinsics: Optional[str] = typer.Option(
        None, "--intrinsics", "--calib", help="fx,fy,cx,cy in pixels of the input frames, or a calibration file: "
        "'fx fy cx cy [k1 k2 p1 p2 [k3 [k4 k5 k6]]]' (DPVO, DROID-SLAM) or KITTI's calib.txt (optional with "
        "--dataset)."),
    calib_row: Optional[int] = typer.Option(
        None, "--calib-row", help="The camera's row of a KITTI calib.txt (2 for P2; default: the image "
        "folder's, image_2 -> P2)."),
    model: Optional[Path] = typer.Option(None, "--model", help="Model directory from mvo-export "
                                         "(default: the bundled model)."),
    dataset: Optional[DatasetKind] = typer.Option(
        None, "--dataset", help="INPUT is a dataset sequence: intrinsics, distortion, timestamps, GT from it."),
    distortion: Optional[str] = typer.Option(None, "--distortion", help="k1,k2,p1,p2[,k3[,k4,k5,k6]] (OpenCV's "
                                             "radial-tangential or rational model)."),
    stride: int = STRIDE_OPTION,
    start: int = START_OPTION,
    max_frames: Optional[int] = typer.Option(None, "--max-frames", help="Stop after this many frames."),
    fps: Optional[float] = typer.Option(
        None, "--fps", help="Timestamps = index / fps (image names that are not timestamps; overrides a video's)."),
    output: Optional[Path] = typer.Option(
        None, "--output", "-o", help="Trajectory file (default: ./<sequence>_traj.txt, overwritten; '-': standard "
        "output, the summary then goes to stderr)."),
    fmt: OutputFormat = FORMAT_OPTION,
    motions: Optional[Path] = typer.Option(
        None, "--motions", help="Also write the raw motion of every pair: 'tx ty tz rx ry rz' (NED, after pose_std; "
        "'-': standard output)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure of the run: .png, .pdf or .svg (with matplotlib: "
                                        "the trajectory coloured by ATE, the error over time, x/y/z and roll/pitch/yaw; "
                                        "else a top-down PNG)."),
    device: Device = DEVICE_OPTION,
    threads: Optional[int] = typer.Option(None, "--threads", help="CPU threads per graph (default: onnxruntime's)."),
    gt: Optional[Path] = typer.Option(None, "--gt", help="Ground truth (TUM, KITTI, TartanAir, EuRoC csv; with "
                                      "--dataset: that dataset's GT file): evaluated at the end."),
    scale: ScaleMode = SCALE_OPTION,
    t_max_diff: float = T_MAX_DIFF_OPTION,
    resize: ResizePolicy = typer.Option(ResizePolicy.COVER, "--resize", help="cover: scale to cover the model "
                                        "input, centre-crop; official: upscale only (the official CropCenter)."),
    backend: Backend = typer.Option(Backend.BA, "--backend", help="ba: bundle adjustment over flow tracks (one "
                                    "consistent scale, poses final a few keyframes later); none: the network's "
                                    "motions chained as they are (the official path)."),
    track_view: float = typer.Option(1.0, "--track-view", help="With --backend ba: track points on the "
                                     "source's own pixels, up to this many times the network's input (2 "
                                     "with the default model: 480x640 from a VGA or larger source; 1: on "
                                     "the network's input). "
                                     "Sharper tracks, more back-end time per frame (README: 'Tracks at the "
                                     "source's resolution')."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="The run as JSON: input, model, options, frames, "
                                            "per-stage ms, FPS, the evaluation with ground truth."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress line and no summary (warnings and errors "
                               "still go to stderr)."),
    viz: bool = typer.Option(False, "--viz", help="Watch the run in the Rerun viewer (pip install 'mvoformer[viz]')."),
    rrd: Optional[Path] = typer.Option(None, "--rrd", help="Save the run as a Rerun recording (.rrd) to open later "
                                       "(rerun FILE.rrd)."),
    video_out: Optional[Path] = typer.Option(None, "--video-out", help="A video (.mp4, .avi) of each frame with its "
                                             "flow beside the path so far."),
    version: bool = VERSION_OPTION,
) -> None:
    """Track INPUT and write its trajectory, one pose per line as it is computed (Ctrl-C keeps them all)."""
    from mvoformer.runtime.run.plan import plan
    from mvoformer.runtime.run.report import warnings_to_stderr

    options = RunOptions(input=input, intrinsics=intrinsics, calib_row=calib_row, model=model, dataset=dataset,
                         distortion=distortion,
                         stride=stride, start=start, max_frames=max_frames, fps=fps, output=output, fmt=fmt,
                         motions=motions, plot=plot, device=device, threads=threads, gt=gt, scale=scale,
                         t_max_diff=t_max_diff, resize=resize, backend=backend, track_view=track_view,
                         json=json_out, quiet=quiet,
                         viz=viz, rrd=rrd, video_out=video_out)
    with warnings_to_stderr() as warnings:
        result = plan(options).execute(warnings)
    to_stdout = STDOUT in (output, motions)
    if to_stdout and isinstance(result.error, BrokenPipeError):  # the reader went away (| head): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nothing more reaches the closed pipe
        raise typer.Exit(BROKEN_PIPE_EXIT_CODE)
    if not quiet:
        typer.echo(result.report, err=to_stdout)  # never mixed into a trajectory on standard output
    if result.error is not None:
        fail(describe(result.error))
    if result.interrupted:
        typer.echo("interrupted: every pose computed so far is in the files above", err=True)
        raise typer.Exit(INTERRUPTED_EXIT_CODE)


def main() -> None:
    run_app(app)


if __name__ == "__main__":
    main()
