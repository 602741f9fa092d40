"""What one odometry run reads: the frames (video, image folder, glob or dataset folder), the camera
calibration and the optional ground truth, resolved and checked before any model is loaded (the
intrinsics' values are checked against the first decoded frame, by the plan).

Ground truth always ends up stamped on the frames' clock: files without timestamps (KITTI, TartanAir)
pair line i with source frame i, so they take the timestamp frame i has (its name's, or i / fps); their
pose count must be the frame count, for a video as for a folder.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mvoformer.runtime.calibration import camera_of_folder
from mvoformer.runtime.camera import Intrinsics, parse_distortion, parse_intrinsics
from mvoformer.runtime.errors import InputError
from mvoformer.runtime.frames import FrameSource
from mvoformer.runtime.limits import check_fps
from mvoformer.runtime.trajectory import Trajectory, read_trajectory

log = logging.getLogger("mvoformer")


@dataclass(frozen=True, eq=False)
class RunInput:
    """The resolved input of a run.

    kind: "video", "images" or a dataset kind ("kitti", ...); intrinsics: pixels of the decoded frames,
    checked against the first frame's size by the plan; ground_truth: on the frames' clock; reads: every
    file the run reads, by what it is ("a frame of the input", "the --gt file", ...), for the outputs'
    check (no output may be one of them).
    """

    source: str
    kind: str
    frames: FrameSource
    intrinsics: Intrinsics
    distortion: tuple[float, ...] | None
    ground_truth: Trajectory | None
    ground_truth_source: str | None
    reads: dict[str, tuple[Path, ...]]

    @property
    def clock(self) -> str:
        """Where the timestamps come from, for the output header and the summary."""
        if self.kind in ("video", "images"):
            return self.frames.clock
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
    if frames.is_video and not frames.frame_count:
        raise InputError(f"{where}: poses without timestamps pair with frames by index, and {frames.source} "
                         "does not say how many frames it has: give ground truth with timestamps (TUM)")
    if len(gt) != frames.frame_count:
        raise InputError(f"{where}: {len(gt)} poses without timestamps for {frames.frame_count} frames "
                         "(poses pair with frames by index)")
    stamps = np.arange(len(gt)) / frames.rate if frames.is_video else np.asarray(frames.times, dtype=np.float64)
    return Trajectory(gt.poses, stamps, gt.convention)


def _enough(frames: FrameSource, source: str) -> FrameSource:
    """Refuse a source known up front to give fewer than two frames (a video that announces no frame
    count is checked when it ends)."""
    if frames.frame_count and len(frames) < 2:
        raise InputError(f"fewer than two frames to track: {source} gives {len(frames)} "
                         f"of {frames.frame_count} after --start {frames.start} / --stride {frames.stride}"
                         + (f" / --max-frames {frames.max_frames}" if frames.max_frames else ""))
    return frames


def _calibration(intrinsics: str | None, distortion: str | None, calib_row: int | None, frames: FrameSource
                 ) -> tuple[Intrinsics | None, tuple[float, ...] | None]:
    """The intrinsics option (numbers or a calibration file, its KITTI row chosen by ``calib_row`` or the
    frames' folder) and the distortion, from the option or the file but not both."""
    folder = None if frames.is_video else camera_of_folder(Path(frames.paths[0]).parent)
    (k, file_dist), dist = parse_intrinsics(intrinsics, calib_row, folder), parse_distortion(distortion)
    if file_dist is not None:
        if dist is not None:
            raise InputError(f"--distortion is given and the calibration file {intrinsics} holds distortion too")
        dist = file_dist
    return k, dist


def open_input(source: str, dataset: str | None = None, intrinsics: str | None = None,
               distortion: str | None = None, gt: str | Path | None = None, fps: float | None = None,
               start: int = 0, stride: int = 1, max_frames: int | None = None,
               calib_row: int | None = None) -> RunInput:
    """Resolve INPUT and the calibration / ground-truth options; one-line `InputError`/`DatasetError`/
    `TrajectoryFormatError` on bad input. With ``dataset``, the dataset's intrinsics, distortion,
    timestamps and ground truth are used unless given explicitly (``gt`` is then read as that
    dataset's ground-truth file)."""
    check_fps(fps)
    reads: dict[str, tuple[Path, ...]] = {}
    if intrinsics is not None and Path(intrinsics).is_file():
        reads["the calibration file"] = (Path(intrinsics),)
    if gt is not None:
        reads["the --gt file"] = (Path(gt),)
    if dataset is not None:
        from mvoformer.runtime.datasets import read_dataset

        seq = read_dataset(source, dataset, gt=gt)
        if fps is not None:
            log.warning("--fps is ignored with --dataset: the dataset's own timestamps are used")
        frames = _enough(FrameSource.from_paths(seq.frames, seq.timestamps, start, stride, max_frames,
                                                clock=f"the {seq.kind.value} dataset's timestamps"), source)
        k, dist = _calibration(intrinsics, distortion, calib_row, frames)
        reads.update({"a frame of the input": seq.frames, "a file of the dataset": seq.sources})
        ground_truth = seq.ground_truth
        gt_name = str(gt) if gt is not None else (f"{seq.kind.value} dataset {source}" if ground_truth else None)
        return RunInput(source, seq.kind.value, frames, k or Intrinsics(*seq.intrinsics),
                        dist if dist is not None else seq.distortion, ground_truth, gt_name, reads)
    frames = _enough(FrameSource(source, fps, start, stride, max_frames), source)
    k, dist = _calibration(intrinsics, distortion, calib_row, frames)
    if k is None:
        raise InputError("--intrinsics fx,fy,cx,cy is required (in pixels of the input frames), "
                         "unless --dataset gives them")
    reads["the input file" if frames.is_video else "a frame of the input"] = \
        (Path(source),) if frames.is_video else tuple(map(Path, frames.paths))
    ground_truth = _stamp(read_trajectory(gt), frames, str(gt)) if gt is not None else None
    return RunInput(source, "video" if frames.is_video else "images", frames, k, dist, ground_truth,
                    None if gt is None else str(gt), reads)
