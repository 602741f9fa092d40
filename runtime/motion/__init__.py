"""Motion sources: what gives the raw motion of each frame pair to `runtime.odometry.Odometry`.

A source ``encode``s every preprocessed frame once (its per-frame work, cached by the odometry for the next
pair) and turns a pair of encodings into a `PairMotion`. Two sources exist: `network.NetworkMotion` (the
exported graphs on onnxruntime: Sea-RAFT graphs or DIS, DINO, the pose network) and
`classical.ClassicalMotion` (DIS flow both ways, essential matrix, recoverPose). Each source keeps its
per-stage times in ``times``, the odometry adds its preprocessing to them, and the run's summary prints them.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from mvoformer.runtime.camera import Intrinsics


@dataclass
class StageTimes:
    """Seconds and calls per stage name ("preprocess", "dis_flow", a graph's name, ...)."""

    seconds: dict[str, float] = field(default_factory=lambda: defaultdict(float))
    calls: dict[str, int] = field(default_factory=lambda: defaultdict(int))

    def add(self, stage: str, dt: float) -> None:
        self.seconds[stage] += dt
        self.calls[stage] += 1

    def ms_per_call(self) -> dict[str, float]:
        return {k: 1e3 * v / max(self.calls[k], 1) for k, v in self.seconds.items()}

    @contextmanager
    def timed(self, stage: str) -> Iterator[None]:
        """Time the block (counted only when it completes)."""
        t0 = time.perf_counter()
        yield
        self.add(stage, time.perf_counter() - t0)


@dataclass(frozen=True, eq=False)
class PairMotion:
    """What a source computed for one pair (t-1, t)."""

    motion: np.ndarray  # (6,) float64 raw motion [t, rotvec] of frame t in t-1, NED, after pose_std
    flow: np.ndarray | None = None  # (1, 2, H, W) float32 t-1 -> t at the model input size, as computed
    flow_back: np.ndarray | None = None  # (1, 2, H, W) t -> t-1, where the source computes it (classical)
    uncertainty: np.ndarray | None = None  # (1, 1, h, w) the full pose network's uncertainty map


def flow_hw2(flow: np.ndarray) -> np.ndarray:
    """(1, 2, H, W) flow as PairMotion holds it -> (H, W, 2) float32, the layout OpenCV takes."""
    return np.ascontiguousarray(flow.reshape(2, *flow.shape[-2:]).transpose(1, 2, 0), dtype=np.float32)


class MotionSource(Protocol):
    input_size: tuple[int, int]  # (H, W) of the preprocessed frames
    times: StageTimes

    def encode(self, image: np.ndarray) -> object:
        """Per-frame work on (1, 3, H, W) float32 RGB [0, 255]; the result is kept for the next pair."""

    def pair(self, prev: object, cur: object, layer: np.ndarray, intrinsics: Intrinsics) -> PairMotion:
        """The motion of ``cur`` in ``prev`` (two ``encode`` results). The camera of the preprocessed frames
        comes both ways: layer (1, 2, H, W), the network's intrinsics layer, and intrinsics, its numbers."""
