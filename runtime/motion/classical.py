"""The classical baseline as a motion source: OpenCV DIS flow both ways -> essential matrix -> recoverPose.

Sees what the network sees: `Odometry` preprocesses every frame the same way (undistortion, resize +
centre crop to ``input_size``, intrinsics following); `encode` takes the grey image of the network's DIS
path. Per pair, DIS flow t-1 -> t and t -> t-1 feed the two-view geometry of `two_view` at the
preprocessed intrinsics; the motion is the 6-vector [t, rotvec] of frame t in frame t-1 in the NED camera
frame, with a unit-length translation (zero where the pair is degenerate), chained by the same `PoseChain`.
Both flows travel in the `PairMotion`.

    vo = Odometry(intrinsics=(fx, fy, cx, cy), motion=ClassicalMotion(input_size=(480, 640)))
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.dis_flow import DISFlow, DISParams, grey_u8
from mvoformer.runtime.motion import PairMotion, StageTimes, flow_hw2
from mvoformer.runtime.motion.two_view import ClassicalConfig, PairEstimate, correspondences, estimate_pair

MODEL_INPUT_SIZE = (480, 640)  # (height, width): the network's input, so both see identical frames


@dataclass
class ClassicalStats:
    """What a run did: frames, pairs, degenerate pairs by reason, per-pair points/inliers/parallax, times."""

    frames: int = 0
    skipped: int = 0
    seconds: float = 0.0  # wall time of the whole run, decoding included
    cpu_seconds: float = 0.0  # process CPU time of the run, all threads (steadier than wall on a shared machine)
    points: list[int] = field(default_factory=list)
    inliers: list[int] = field(default_factory=list)
    parallax_px: list[float] = field(default_factory=list)
    degenerate: list[str | None] = field(default_factory=list)  # per pair: a `Degenerate` value or None
    times: StageTimes = field(default_factory=StageTimes)

    def add(self, est: PairEstimate) -> None:
        self.points.append(est.points)
        self.inliers.append(est.inliers)
        self.parallax_px.append(est.parallax_px)
        self.degenerate.append(None if est.degenerate is None else est.degenerate.value)

    @property
    def pairs(self) -> int:
        return len(self.degenerate)

    def summary(self) -> dict:
        reasons = Counter(r for r in self.degenerate if r is not None)
        per_frame = self.seconds / self.frames if self.frames else 0.0
        return {
            "frames": self.frames, "skipped": self.skipped, "pairs": self.pairs,
            "degenerate": int(sum(reasons.values())), "degenerate_by_reason": dict(reasons),
            "mean_points": float(np.mean(self.points)) if self.points else 0.0,
            "mean_inliers": float(np.mean(self.inliers)) if self.inliers else 0.0,
            "median_parallax_px": float(np.median(self.parallax_px)) if self.parallax_px else 0.0,
            "seconds": self.seconds, "ms_per_frame": 1e3 * per_frame,
            "cpu_ms_per_frame": 1e3 * self.cpu_seconds / self.frames if self.frames else 0.0,
            "stage_ms_per_call": self.times.ms_per_call(),
        }


class ClassicalMotion:
    """The classical baseline as a `MotionSource`; ``stats`` records every pair, ``last`` the latest one."""

    def __init__(self, input_size: tuple[int, int] = MODEL_INPUT_SIZE, dis: DISParams = DISParams(),
                 config: ClassicalConfig = ClassicalConfig()) -> None:
        self.input_size = (int(input_size[0]), int(input_size[1]))
        self.config = config
        self.dis = DISFlow(dis)
        self.stats = ClassicalStats()
        self.last: PairEstimate | None = None

    @property
    def times(self) -> StageTimes:
        return self.stats.times

    def encode(self, image: np.ndarray) -> np.ndarray:
        self.stats.frames += 1
        return grey_u8(image)  # (H, W) uint8

    def pair(self, prev: np.ndarray, cur: np.ndarray, layer: np.ndarray, intrinsics: Intrinsics) -> PairMotion:
        with self.times.timed("dis_flow"):
            fw = self.dis(prev, cur)  # (1, 2, H, W)
        with self.times.timed("dis_flow"):
            bw = self.dis(cur, prev)
        step = self.config.grid_step
        p1, p2 = correspondences(flow_hw2(fw), flow_hw2(bw), step, self.config.fb_threshold)
        h, w = prev.shape
        grid = len(range(step // 2, h, step)) * len(range(step // 2, w, step))
        with self.times.timed("geometry"):
            self.last = estimate_pair(p1, p2, intrinsics.matrix(), self.config, grid)
        self.stats.add(self.last)
        return PairMotion(self.last.motion, fw, flow_back=bw)
