"""mvo-batch INPUTS... --out DIR: mvo-run on many sequences at once, on Ray, with one report.

Examples:
  mvo-batch archive/*.mp4 --intrinsics 718.9,718.9,607.2,185.2 --out runs/archive   # local Ray, every core
  mvo-batch /data/kitti/dataset --dataset kitti --scale gt --out runs/kitti          # every KITTI sequence
  mvo-batch fleet.csv --out runs/fleet --address auto --threads 2                    # a Ray cluster
  mvo-batch clips/ --intrinsics calib.txt --out runs/clips --engine local            # one process, no Ray
"""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from mvoformer.cli.common import VERSION_OPTION, Command, command_app, run_app
from mvoformer.cli.run_options import (DEVICE_OPTION, FORMAT_OPTION, SCALE_OPTION, START_OPTION, STRIDE_OPTION,
                                       T_MAX_DIFF_OPTION)
from mvoformer.runtime.backend import Backend
from mvoformer.runtime.batch.options import BatchOptions, Engine
from mvoformer.runtime.datasets.sequence import DatasetKind
from mvoformer.runtime.errors import one_line_errors
from mvoformer.runtime.pose_chain import ScaleMode
from mvoformer.runtime.preprocess import ResizePolicy
from mvoformer.runtime.providers import Device
from mvoformer.runtime.run.options import RunOptions
from mvoformer.runtime.trajectory import OutputFormat

FAILED_EXIT_CODE = 1  # the batch ran, some sequences failed: the report names them
INTERRUPTED_EXIT_CODE = 130  # 128 + SIGINT, as mvo-run

app = command_app("Monocular visual odometry on many sequences at once (Ray), with one report.")


@app.command(cls=Command, name="mvo-batch")
@one_line_errors
def batch(
    inputs: List[str] = typer.Argument(..., help="Videos, image folders, globs, folders of videos, list files "
                                       "(.txt/.csv: 'path [intrinsics [gt]]' per line); dataset roots with "
                                       "--dataset."),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder: DIR/<sequence>/ each, DIR/report.json."),
    dataset: Optional[DatasetKind] = typer.Option(
        None, "--dataset", help="Inputs are dataset roots: every sequence folder of this layout below them."),
    intrinsics: Optional[str] = typer.Option(
        None, "--intrinsics", help="fx,fy,cx,cy or a calibration file, for every sequence whose list line or "
        "dataset gives none."),
    distortion: Optional[str] = typer.Option(None, "--distortion", help="k1,k2,p1,p2[,k3] for every sequence."),
    model: Optional[Path] = typer.Option(None, "--model", help="Model directory from mvo-export (default: the "
                                         "bundled model); on a cluster, a path every node has."),
    stride: int = STRIDE_OPTION,
    start: int = START_OPTION,
    max_frames: Optional[int] = typer.Option(None, "--max-frames", help="Stop each sequence after this many frames."),
    fps: Optional[float] = typer.Option(None, "--fps", help="Timestamps = index / fps."),
    fmt: OutputFormat = FORMAT_OPTION,
    device: Device = DEVICE_OPTION,
    scale: ScaleMode = SCALE_OPTION,
    t_max_diff: float = T_MAX_DIFF_OPTION,
    resize: ResizePolicy = typer.Option(ResizePolicy.COVER, "--resize", help="cover or official (as mvo-run)."),
    backend: Backend = typer.Option(Backend.BA, "--backend", help="ba: bundle adjustment; none: the network's "
                                    "motions chained (as mvo-run)."),
    track_view: float = typer.Option(1.0, "--track-view", help="With --backend ba: the back end's tracks on "
                                     "the source's pixels, up to this many times the network's input (as mvo-run)."),
    engine: Engine = typer.Option(Engine.RAY, "--engine", help="ray: one task per sequence; local: one after the "
                                  "other in this process (no Ray needed)."),
    address: Optional[str] = typer.Option(None, "--address", help="Ray cluster: auto, or ray://host:port "
                                          "(default: a local Ray on this machine's cores)."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Sequences at once (default: cores // threads)."),
    threads: Optional[int] = typer.Option(None, "--threads", help="onnxruntime and OpenCV threads per worker "
                                          "(default: cores // workers)."),
    version: bool = VERSION_OPTION,
) -> None:
    """Run every sequence of INPUTS as mvo-run would; a rerun keeps the complete ones."""
    from mvoformer.runtime.batch.driver import run_batch
    from mvoformer.runtime.run.report import warnings_to_stderr

    run = RunOptions(input="", intrinsics=intrinsics, model=model, dataset=dataset, distortion=distortion,
                     stride=stride, start=start, max_frames=max_frames, fps=fps, fmt=fmt, device=device,
                     threads=threads, scale=scale, t_max_diff=t_max_diff, resize=resize, backend=backend,
                     track_view=track_view)
    options = BatchOptions(inputs=tuple(inputs), out=out, run=run, engine=engine, address=address, workers=workers)
    with warnings_to_stderr():
        result = run_batch(options)
    typer.echo(result.table)
    if result.interrupted:
        typer.echo("interrupted: every finished sequence is in the output folder; run again to do the rest",
                   err=True)
        raise typer.Exit(INTERRUPTED_EXIT_CODE)
    if result.failed:
        raise typer.Exit(FAILED_EXIT_CODE)


def main() -> None:
    run_app(app)


if __name__ == "__main__":
    main()
