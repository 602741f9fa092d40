"""What one odometry run reads: the frames (video, image folder, glob or dataset folder), the camera
calibration and the optional ground truth, resolved and checked before any model is loaded (the
intrinsics' values are checked against the first decoded frame, by the plan).

Ground truth always ends up stamped on the frames' clock: files without timestamps (KITTI, TartanAir)
pair line i with source frame i, so they take the timestamp frame i has (its name's, or i / fps).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mvoformer.runtime.camera import Intrinsics, parse_distortion, parse_intrinsics
from mvoformer.runtime.errors import InputError
from mvoformer.runtime.frames import FrameSource
from mvoformer.runtime.trajectory import Trajectory, read_trajectory

log = logging.getLogger("mvoformer")


@dataclass(frozen=True, eq=False)
class RunInput:
    """The resolved input of a run.

    kind: "video", "images" or a dataset kind ("kitti", ...); intrinsics: pixels of the decoded frames,
    checked against the first frame's size by the plan; ground_truth: on the frames' clock.
    """

    source: str
    kind: str
    frames: FrameSource
    intrinsics: Intrinsics
    distortion: tuple[float, ...] | None
    ground_truth: Trajectory | None
    ground_truth_source: str | None

    @property
    def clock(self) -> str:
        """Where the timestamps come from, for the output header."""
        if self.kind == "video":
            return "video frame index / --fps" if self.frames.fps else "video container presentation time"
        if self.kind == "images":
            return "image file names (or index / fps where names only count frames)"
        return f"the {self.kind} dataset's timestamps"

    def planned_timestamps(self) -> np.ndarray:
        """(K,) timestamps of the frames the run will read, as far as they are known up front (a video's
        are index / rate; its container times may differ slightly)."""
        f = self.frames
        indices = np.arange(f.start, f.frame_count, f.stride)
        if f.max_frames:
            indices = indices[:f.max_frames]
        if f.is_video:
            return indices / f.rate
        return np.asarray(f.times, dtype=np.float64)[indices]


def _stamp(gt: Trajectory, frames: FrameSource, where: str) -> Trajectory:
    """Give a timestamp-less ground truth the timestamps of the source frames with the same index."""
    if gt.timestamps is not None:
        return gt
    if frames.is_video:
        stamps = np.arange(len(gt)) / frames.rate
    else:
        if len(gt) != frames.frame_count:
            raise InputError(f"{where}: {len(gt)} poses without timestamps for {frames.frame_count} frames "
                             "(poses pair with frames by index)")
        stamps = np.asarray(frames.times, dtype=np.float64)
    return Trajectory(gt.poses, stamps, gt.convention)


def _enough(frames: FrameSource, source: str) -> FrameSource:
    """Refuse a source known up front to give fewer than two frames (a video that announces no frame
    count is checked when it ends)."""
    if frames.frame_count and len(frames) < 2:
        raise InputError(f"fewer than two frames to track: {source} gives {len(frames)} "
                         f"of {frames.frame_count} after --start {frames.start} / --stride {frames.stride}"
                         + (f" / --max-frames {frames.max_frames}" if frames.max_frames else ""))
    return frames


def open_input(source: str, dataset: str | None = None, intrinsics: str | None = None,
               distortion: str | None = None, gt: str | Path | None = None, fps: float | None = None,
               start: int = 0, stride: int = 1, max_frames: int | None = None) -> RunInput:
    """Resolve INPUT and the calibration / ground-truth options; one-line `InputError`/`DatasetError`/
    `TrajectoryFormatError` on bad input. With ``dataset``, the dataset's intrinsics, distortion,
    timestamps and ground truth are used unless given explicitly (``gt`` is then read as that
    dataset's ground-truth file)."""
    (k, file_dist), dist = parse_intrinsics(intrinsics), parse_distortion(distortion)
    if file_dist is not None:
        if dist is not None:
            raise InputError(f"--distortion is given and the calibration file {intrinsics} holds distortion too")
        dist = file_dist
    if fps is not None and not fps > 0:
        raise InputError(f"--fps must be positive, got {fps:g}")
    if dataset is not None:
        from mvoformer.runtime.datasets import read_dataset

        seq = read_dataset(source, dataset, gt=gt)
        if fps is not None:
            log.warning("--fps is ignored with --dataset: the dataset's own timestamps are used")
        frames = _enough(FrameSource.from_paths(seq.frames, seq.timestamps, start, stride, max_frames), source)
        ground_truth = seq.ground_truth
        gt_name = str(gt) if gt is not None else (f"{seq.kind.value} dataset {source}" if ground_truth else None)
        return RunInput(source, seq.kind.value, frames, k or Intrinsics(*seq.intrinsics),
                        dist if dist is not None else seq.distortion, ground_truth, gt_name)
    if k is None:
        raise InputError("--intrinsics fx,fy,cx,cy is required (in pixels of the input frames), "
                         "unless --dataset gives them")
    frames = _enough(FrameSource(source, fps, start, stride, max_frames), source)
    ground_truth = _stamp(read_trajectory(gt), frames, str(gt)) if gt is not None else None
    return RunInput(source, "video" if frames.is_video else "images", frames, k, dist, ground_truth,
                    None if gt is None else str(gt))
