"""The embeddable odometry: decoded frames in, camera poses out, composed of four parts.

    frame -> Preprocessor (built at the first frame: undistortion, resize + centre crop, intrinsics layer)
          -> motion source: encode the frame once, then the pair (previous frame, this one) -> PairMotion
          -> trajectory stage: the frames whose motion is now final (the back end, ``backend="ba"``: bundle
             adjustment over flow tracks, a few keyframes late; ``"none"``: this one, at once)
          -> PoseChain: each final motion, scaled as asked, chained into the next camera pose

Poses are chained as the official ``motion_ses2pose_quats`` does (P_t = P_{t-1} @ M_t, first pose identity)
and returned in the camera convention users expect (x right, y down, z forward). Each `Pose` carries the
source's raw motion of its pair, so motion files hold what the network (or the baseline) said. Memory is
constant: the previous frame's encoding and the current pose (plus what a stage holds back).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.dis_flow import grey_u8
from mvoformer.runtime.limits import check_threads
from mvoformer.runtime.model_dir import ModelSpec, load_model_dir
from mvoformer.runtime.motion import MotionSource, StageTimes
from mvoformer.runtime.motion.network import NetworkMotion
from mvoformer.runtime.pose_chain import PoseChain, ScaleMode
from mvoformer.runtime.preprocess import Preprocessor, ResizePolicy
from mvoformer.runtime.providers import Device
from mvoformer.runtime.backend import Backend, make_stage
from mvoformer.runtime.stage import Final, FrameRecord, TrackingView, TrajectoryStage, view_size


def provisional(stage: TrajectoryStage, chain: PoseChain) -> tuple[FrameRecord, np.ndarray] | None:
    """The newest frame ``stage`` holds back and its pose (4, 4), as the stage now estimates it, chained on
    ``chain`` without stepping it (as the final one will be); None where the stage holds nothing (or has no
    ``peek``)."""
    held = stage.peek() if hasattr(stage, "peek") else []
    if not held:
        return None
    return held[-1][0], chain.after(np.stack([m for _, m in held]), [r.step_length for r, _ in held])


@dataclass(frozen=True)
class Pose:
    timestamp: float
    matrix: np.ndarray  # (4, 4) camera-to-world, camera convention (x right, y down, z forward)
    motion: np.ndarray | None  # (6,) the source's raw motion of this frame in the previous one (NED, after
    # pose_std); None for the first frame
    record: FrameRecord | None = None  # what the pose was computed from: the preprocessed frame, its camera,
    # the pair's flow (for viewers and overlays)


class Odometry:
    """Monocular visual odometry over a stream of frames.

    >>> vo = Odometry("model_dir", intrinsics=(fx, fy, cx, cy))
    >>> for frame, t in stream:               # frame: (H, W, 3) BGR uint8 as cv2 decodes it
    ...     for pose in vo.track(frame, t):   # the poses now final (with backend "none": this frame's)
    ...         print(pose.matrix)            # (4, 4) camera-to-world
    >>> vo.latest()                           # the newest frame's pose now (the back end may refine it)
    >>> vo.finish()                           # the poses the back end still holds, at the end

    ``model_dir``: a model directory (`ModelSpec` or path; None: the bundled default model) for the
    network, or ``motion``: another `MotionSource` (then no model directory). ``backend``: a `Backend`
    name (``"ba"``, the default, or ``"none"``: the official chaining) or a `TrajectoryStage` of one's own.
    """

    def __init__(self, model_dir: str | Path | ModelSpec | None = None, *,
                 intrinsics: Intrinsics | tuple[float, float, float, float],
                 distortion: tuple[float, ...] | None = None, device: Device | str = Device.AUTO,
                 threads: int | None = None, scale: ScaleMode | str = ScaleMode.NETWORK,
                 resize: ResizePolicy | str = ResizePolicy.COVER, bgr: bool = True,
                 motion: MotionSource | None = None, backend: Backend | str | TrajectoryStage = Backend.BA):
        if motion is not None and model_dir is not None:
            raise ValueError("Odometry: give a model directory or a motion source, not both")
        check_threads(threads, "threads")
        if motion is None:
            spec = model_dir if isinstance(model_dir, ModelSpec) else load_model_dir(model_dir)
            motion = NetworkMotion(spec, device, threads)
        self.motion = motion
        self.intrinsics = intrinsics if isinstance(intrinsics, Intrinsics) else Intrinsics(*map(float, intrinsics))
        self.distortion = tuple(distortion) if distortion else None
        self.resize = ResizePolicy(resize)
        self.bgr = bgr
        self.chain = PoseChain(scale)
        self.stage = make_stage(backend) if isinstance(backend, (Backend, str)) else backend
        self.reset()

    @property
    def times(self) -> StageTimes:
        return self.motion.times

    @property
    def providers(self) -> list[str]:
        """onnxruntime's providers in use (the network source only)."""
        return self.motion.providers

    def reset(self) -> None:
        """Start a new sequence: the next frame gets the identity pose (and may have another size)."""
        self._prev: object | None = None
        self.preprocess: Preprocessor | None = None
        self.view: Preprocessor | None = None  # the stage's finer view of the frames, where it asks for one
        self.chain.reset()
        self.stage.reset()
        self.frames = 0
        self._last: Pose | None = None  # the newest final pose

    def check_frame(self, frame: np.ndarray) -> None:
        """Preprocess ``frame`` as `track` would, without tracking it: what this odometry cannot take (its
        intrinsics, its distortion, its type or channels, a size other than the stream's) raises here, so
        a caller can learn it before opening any output."""
        self._preprocessor(frame)(frame, self.bgr)

    def _preprocessor(self, frame: np.ndarray) -> Preprocessor:
        if self.preprocess is None:
            self.preprocess = Preprocessor(frame.shape[:2], self.motion.input_size, self.intrinsics,
                                           self.distortion, self.resize)
            # a stage that tracks points on a finer view of the same crop (`TrackingView`) gets one
            size = view_size(self.motion.input_size, getattr(self.stage, "view_scale", 1.0), self.preprocess.crop.scale)
            self.view = None if size is None else Preprocessor(frame.shape[:2], size, self.intrinsics,
                                                               self.distortion, self.resize)
        return self.preprocess

    def track(self, frame: np.ndarray, timestamp: float | None = None, step_length: float | None = None) -> list[Pose]:
        """Add one decoded frame; returns the poses now final, in frame order. ``step_length`` (scale mode
        ``gt``) is the length the translation of this frame's step is rescaled to."""
        self._preprocessor(frame)
        with self.times.timed("preprocess"):
            image = self.preprocess(frame, self.bgr)  # (1, 3, H, W)
        cur = self.motion.encode(image)
        prev, self._prev = self._prev, cur
        k = self.preprocess.intrinsics  # of the preprocessed frames
        pair = None if prev is None else self.motion.pair(prev, cur, self.preprocess.layer, k)
        ts = float(self.frames if timestamp is None else timestamp)
        with self.times.timed("backend"):  # the view is the back end's cost: only it reads it
            view = None if self.view is None else TrackingView(grey_u8(self.view(frame, self.bgr)),
                                                               self.view.pixel_intrinsics)
            record = FrameRecord(self.frames, ts, image, k, pair, step_length, self.preprocess.pixel_intrinsics,
                                 view)
            self.frames += 1
            final = self.stage.push(record)
        return self._poses(final)

    def finish(self) -> list[Pose]:
        """The poses the stage still holds (end of the stream, or a stop): flushed through the chain."""
        with self.times.timed("backend"):
            final = self.stage.flush()
        return self._poses(final)

    def latest(self) -> Pose | None:
        """The newest frame's pose as it stands now, at no latency (None before the first frame): the final
        one where the stage has released it, else the stage's current estimate, chained from the last final
        pose as `track` will chain the final one (which the window may still move: it comes from `track`
        later). The chain itself does not move; a stage without ``peek`` gives its newest final pose."""
        found = provisional(self.stage, self.chain)
        if found is None:
            return self._last
        record, matrix = found
        return Pose(record.timestamp, matrix, record.pair.motion, record)

    def _poses(self, final: Final) -> list[Pose]:
        poses = [self._pose(record, motion) for record, motion in final]
        if poses:
            self._last = poses[-1]
        return poses

    def _pose(self, record: FrameRecord, motion: np.ndarray | None) -> Pose:
        if motion is None:
            return Pose(record.timestamp, self.chain.pose, None, record)
        return Pose(record.timestamp, self.chain.step(motion, record.step_length), record.pair.motion, record)
