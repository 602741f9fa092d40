"""The trajectory stage: between a motion source and the pose chain, it decides when a frame's motion is final.

The odometry hands every tracked frame to the stage as a `FrameRecord`; the stage answers with the frames
that are now final, in frame order, each with its final motion. A stage that refines motions over a window
(bundle adjustment over flow tracks) holds frames back until they are settled, so it may answer with none
now and several later; ``flush`` releases the rest at the end of a stream (or on Ctrl-C), and ``peek``
shows them as they stand now without releasing them (the newest pose at no latency, for control loops and
live views). `PassThrough` makes every frame final at once with the source's own motion: the runtime's
behaviour without a back end.

A stage that tracks points may ask for the frames finer than the network's input: its ``view_scale``
(optional; 1 without) is how much finer, and each record then carries that `TrackingView` of the same crop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.motion import PairMotion


@dataclass(frozen=True, eq=False)
class TrackingView:
    """The frame as a stage that tracks points sees it (`view_size`): the network's crop of the source at
    a finer resolution, grey."""

    grey: np.ndarray  # (h, w) uint8
    intrinsics: Intrinsics  # OpenCV's pixel-centre convention, for these pixels


def view_size(network: tuple[int, int], scale: float, network_scale: float) -> tuple[int, int] | None:
    """(h, w) of a tracking view of the network's crop at up to ``scale`` times its (h, w) ``network`` size,
    never finer than the source's own pixels (``network_scale``: the factor the network's input resizes the
    source frames by); None where that is no finer than the network's input (a source no larger than it)."""
    factor = min(float(scale), 1.0 / network_scale)
    if factor <= 1.0 + 1e-6:
        return None
    return int(round(network[0] * factor)), int(round(network[1] * factor))


@dataclass(frozen=True, eq=False)
class FrameRecord:
    index: int  # 0-based position in the sequence (frames tracked so far)
    timestamp: float  # seconds
    image: np.ndarray  # (1, 3, H, W) float32 RGB [0, 255], preprocessed
    intrinsics: Intrinsics  # of the preprocessed image
    pair: PairMotion | None  # the source's result for (previous frame, this one); None for the first frame
    step_length: float | None  # scale mode gt: the ground-truth length of this step
    # the same camera in OpenCV's pixel-centre convention, for geometry on the image's pixels (the back end);
    # None: as ``intrinsics``
    pixel_intrinsics: Intrinsics | None = None
    # the frame at the stage's tracking resolution, where it asks for one finer than ``image`` (`view_size`)
    view: TrackingView | None = None


Final = list[tuple[FrameRecord, np.ndarray | None]]  # (record, final motion (6,) NED; None for a first frame)


class TrajectoryStage(Protocol):
    def push(self, record: FrameRecord) -> Final:
        """Add a tracked frame; returns the frames now final, in order, with their final motions."""

    def flush(self) -> Final:
        """The frames still held, in order (end of stream, Ctrl-C)."""

    def peek(self) -> Final:
        """The frames still held, in order, with their motions as the stage now estimates them, without
        releasing them (they may still change): what a caller needs for the newest pose at no latency."""

    def reset(self) -> None:
        """Forget the sequence (the next record starts a new one)."""

    def describe(self) -> str:
        """One line for the output header: which stage ran, and its latency."""

    def summary(self) -> str | None:
        """One line for the end of a run (what it did), or None."""


class PassThrough:
    """Every frame final at once, its motion the source's."""

    def describe(self) -> str:
        return "none: the motion source's motions chained as they are (the official path), poses final at once"

    def summary(self) -> str | None:
        return None

    def push(self, record: FrameRecord) -> Final:
        return [(record, None if record.pair is None else record.pair.motion)]

    def flush(self) -> Final:
        return []

    def peek(self) -> Final:
        return []

    def reset(self) -> None:
        pass
