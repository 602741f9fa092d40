"""Every option of a run, typed: what mvo-run's command line maps to before `plan` checks it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mvoformer.runtime.backend import Backend
from mvoformer.runtime.datasets.sequence import DatasetKind
from mvoformer.runtime.pose_chain import ScaleMode
from mvoformer.runtime.preprocess import ResizePolicy
from mvoformer.runtime.providers import Device
from mvoformer.runtime.trajectory import OutputFormat


@dataclass(frozen=True)
class RunOptions:
    input: str  # a video, an image folder or glob; a dataset folder with ``dataset``; a camera or stream URL
    intrinsics: str | None = None  # "fx,fy,cx,cy" or a calibration file (optional with ``dataset``)
    calib_row: int | None = None  # the camera's projection row of a KITTI calib.txt
    model: Path | None = None  # a model directory; None: the bundled default model
    dataset: DatasetKind | None = None
    distortion: str | None = None  # "k1,k2,p1,p2[,k3]"
    stride: int = 1
    start: int = 0
    max_frames: int | None = None
    fps: float | None = None  # timestamps = index / fps
    output: Path | None = None  # None: ./<input name>_traj.txt
    fmt: OutputFormat = OutputFormat.TUM
    motions: Path | None = None  # also write the raw motions here
    plot: Path | None = None
    device: Device = Device.AUTO
    threads: int | None = None
    gt: Path | None = None  # ground truth (with ``dataset``: that dataset's GT file)
    scale: ScaleMode = ScaleMode.NETWORK
    t_max_diff: float = 0.01  # s, ground-truth association
    resize: ResizePolicy = ResizePolicy.COVER
    backend: Backend = Backend.BA
    track_view: float = 1.0  # the back end's tracks on the source's pixels, up to this times the network's input
    json: Path | None = None  # the run as JSON (`runtime.run.record`)
    quiet: bool = False  # no progress line and no summary (warnings and errors still)
    viz: bool = False  # open a Rerun viewer on the run
    rrd: Path | None = None  # write a Rerun recording of the run
    video_out: Path | None = None  # a video of the frames with their flow beside the path
