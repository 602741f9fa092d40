"""The tracking loop, written once: frames in, final poses out, the stage flushed at the end.

`track_frames` feeds every decoded frame to an `Odometry` (with its ground-truth step length in scale mode
``gt``) and yields each pose as soon as it is final; when the frames run out, or ``stop()`` turns true
after a frame, it yields what the stage still holds (``Odometry.finish``). mvo-run's plan writes the poses
as they come, the classical baseline's command does the same, the accuracy benchmark keeps them in a
`PoseLog`. Errors (a frame of another size, ...) and KeyboardInterrupt reach the caller, who decides what
they mean; `StopOnSignal` turns the first Ctrl-C into ``stop()``.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterable, Iterator

import numpy as np

from mvoformer.runtime.frames import Frame
from mvoformer.runtime.gt_steps import GroundTruthSteps
from mvoformer.runtime.odometry import Odometry, Pose
from mvoformer.runtime.trajectory import Convention, Trajectory


def track_frames(odometry: Odometry, frames: Iterable[Frame], steps: GroundTruthSteps | None = None,
                 stop: Callable[[], bool] = lambda: False, tracked: Callable[[], None] | None = None
                 ) -> Iterator[Pose]:
    """Every final pose of ``frames``, in frame order; ``steps`` gives scale mode ``gt`` its step lengths;
    ``tracked`` is called after each frame is tracked and its final poses taken (a live view asks for the
    newest pose there)."""
    prev_t: float | None = None
    for frame in frames:
        step = steps.length(prev_t, frame.timestamp) if steps is not None and prev_t is not None else None
        yield from odometry.track(frame.image, frame.timestamp, step)
        if tracked is not None:
            tracked()
        prev_t = frame.timestamp
        if stop():
            break
    yield from odometry.finish()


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


class PoseLog:
    """Poses kept in memory: the trajectory (camera convention, the frames' timestamps) and the raw motions."""

    def __init__(self) -> None:
        self.timestamps: list[float] = []
        self.matrices: list[np.ndarray] = []  # (4, 4) each
        self.motions: list[np.ndarray] = []  # (6,) each, one per pose after the first

    def __len__(self) -> int:
        return len(self.matrices)

    def add(self, pose: Pose) -> None:
        self.timestamps.append(pose.timestamp)
        self.matrices.append(pose.matrix)
        if pose.motion is not None:
            self.motions.append(pose.motion)

    def trajectory(self) -> Trajectory:
        return Trajectory(np.stack(self.matrices), np.array(self.timestamps), Convention.CAMERA.value)

    def motion_array(self) -> np.ndarray:
        """(N - 1, 6) raw motions, NED [t, rotvec], before any scale mode."""
        return np.asarray(self.motions, dtype=np.float64).reshape(-1, 6)
