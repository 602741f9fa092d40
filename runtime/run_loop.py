"""The streaming loop of a run: frames in, poses (and motions) written one line at a time.

Stopping keeps every pose computed: the first Ctrl-C (SIGINT) lets the current frame finish, then the
loop ends, so the trajectory and motion files always hold the same frames; a second Ctrl-C interrupts
at once. An input error in the middle of the stream (a frame of another size) ends the loop the same
way and is returned, not raised, so the caller can report what was written before the error.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Protocol

import numpy as np

from mvoformer.runtime.frames import Frame
from mvoformer.runtime.gt_steps import GroundTruthSteps
from mvoformer.runtime.model_dir import ModelError, ModelSpec
from mvoformer.runtime.odometry import Odometry, Pose
from mvoformer.runtime.run_outputs import MotionWriter
from mvoformer.runtime.run_report import Progress, RunResult
from mvoformer.runtime.trajectory import TrajectoryWriter


class Tracker(Protocol):
    def track(self, frame: np.ndarray, timestamp: float | None = None,
              step_length: float | None = None) -> Pose: ...


class StopOnSignal:
    """Within ``with``: the first SIGINT sets ``requested``; the next raises KeyboardInterrupt. Outside
    the main thread (where handlers cannot be installed) Ctrl-C raises KeyboardInterrupt as usual."""

    def __init__(self) -> None:
        self.requested = False
        self._previous = None

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> StopOnSignal:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None


def track_stream(tracker: Tracker, frames: Iterable[Frame], trajectory: TrajectoryWriter,
                 motions: MotionWriter | None = None, steps: GroundTruthSteps | None = None,
                 progress: Progress | None = None, keep_poses: bool = False) -> RunResult:
    """Track every frame, writing each pose as it comes; returns what was done (never raises for an
    interruption or an input error: they are in ``interrupted`` / ``error``)."""
    result = RunResult()
    prev_t: float | None = None
    t0 = time.perf_counter()
    with StopOnSignal() as stop:
        try:
            for frame in frames:
                step = steps.length(prev_t, frame.timestamp) if steps is not None and prev_t is not None else None
                pose = tracker.track(frame.image, frame.timestamp, step)
                trajectory.write(pose.matrix, pose.timestamp)
                if pose.motion is not None:
                    if motions is not None:
                        motions.write(pose.motion)
                    result.motions += 1
                result.frames += 1
                prev_t = pose.timestamp
                if keep_poses:
                    result.timestamps.append(pose.timestamp)
                    result.poses.append(pose.matrix)
                if progress is not None:
                    progress.update(result.frames)
                if stop.requested:
                    result.interrupted = True
                    break
        except KeyboardInterrupt:
            result.interrupted = True
        except (ValueError, OSError) as error:  # bad input mid-stream (InputError, ...): stop, keep the files
            result.error = error
    result.seconds = time.perf_counter() - t0
    if progress is not None:
        progress.close()
    return result


def open_odometry(model_dir: str | Path | ModelSpec, **options) -> Odometry:
    """`Odometry(model_dir, **options)`, with onnxruntime's own load failures (a truncated or foreign
    graph file) as a one-line `ModelError` instead of a traceback."""
    from onnxruntime.capi import onnxruntime_pybind11_state as ort_errors

    failures = tuple(getattr(ort_errors, name) for name in
                     ("Fail", "InvalidProtobuf", "InvalidGraph", "NoSuchFile", "NotImplemented", "RuntimeException")
                     if hasattr(ort_errors, name))
    try:
        return Odometry(model_dir, **options)
    except failures as error:
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        where = model_dir.path if isinstance(model_dir, ModelSpec) else model_dir
        raise ModelError(f"{where}: onnxruntime cannot load the model: {first}") from None
