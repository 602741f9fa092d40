"""The embeddable odometry: one frame in, one camera pose out, on onnxruntime.

Per pair (t-1, t) the chain runs each graph once per frame: frame t's flow features and DINO tokens are
computed when t arrives and reused when t+1 does; the flow graph (or DIS) gives the flow t-1 -> t; the
decoder gives the motion of t in t-1 (NED frame, already times pose_std). Poses are chained as the
official ``motion_ses2pose_quats`` does (P_t = P_{t-1} @ M_t, first pose identity) and returned in the
camera convention users expect (x right, y down, z forward). Memory is constant: only frame t-1's cache
and the current pose are kept.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mvoformer.runtime.contract import Configuration, FlowSource, Graph
from mvoformer.runtime.dis_flow import DISFlow, DISParams, grey_u8
from mvoformer.runtime.model_dir import ModelError, ModelSpec, load_model_dir
from mvoformer.runtime.pose_chain import PoseChain, ScaleMode
from mvoformer.runtime.preprocess import Intrinsics, Preprocessor, ResizePolicy
from mvoformer.runtime.providers import Device, create_session, resolve_providers


@dataclass(frozen=True)
class Pose:
    timestamp: float
    matrix: np.ndarray  # (4, 4) camera-to-world, camera convention (x right, y down, z forward)
    motion: np.ndarray | None  # (6,) raw motion of this frame in the previous one (NED, after pose_std)


@dataclass
class StageTimes:
    seconds: dict[str, float] = field(default_factory=lambda: defaultdict(float))
    calls: dict[str, int] = field(default_factory=lambda: defaultdict(int))

    def add(self, stage: str, dt: float) -> None:
        self.seconds[stage] += dt
        self.calls[stage] += 1


class Odometry:
    """Monocular visual odometry over a stream of frames.

    >>> vo = Odometry("model_dir", intrinsics=(fx, fy, cx, cy))
    >>> for frame, t in stream:          # frame: (H, W, 3) BGR uint8 as cv2 decodes it
    ...     pose = vo.track(frame, t)    # pose.matrix: (4, 4) camera-to-world
    """

    def __init__(self, model_dir: str | Path | ModelSpec | None = None,
                 intrinsics: tuple[float, float, float, float] = None,
                 distortion: tuple[float, ...] | None = None, device: Device | str = Device.AUTO,
                 threads: int | None = None, scale: ScaleMode | str = ScaleMode.NETWORK,
                 resize: ResizePolicy | str = ResizePolicy.COVER, bgr: bool = True):
        if intrinsics is None:
            raise ValueError("intrinsics (fx, fy, cx, cy) are required")
        self.spec = model_dir if isinstance(model_dir, ModelSpec) else load_model_dir(model_dir)
        self.intrinsics = Intrinsics(*map(float, intrinsics))
        self.distortion = tuple(distortion) if distortion else None
        self.chain = PoseChain(scale)
        self.resize = ResizePolicy(resize)
        self.bgr = bgr
        self.times = StageTimes()
        providers = resolve_providers(device)  # resolved once: one fallback warning per pipeline
        self.sessions = {g: create_session(p, providers, threads) for g, p in self.spec.graphs.items()}
        self._check_sessions()
        self.dis = DISFlow(DISParams.from_manifest(self.spec.dis_params)) \
            if self.spec.flow_source is FlowSource.DIS else None
        self.reset()

    @property
    def providers(self) -> list[str]:
        return next(iter(self.sessions.values())).get_providers()

    def _check_sessions(self) -> None:
        """The graphs' real inputs and outputs must be the manifest's (a swapped file is refused here)."""
        for graph, session in self.sessions.items():
            entry = self.spec.manifest["graphs"][graph.value]
            for kind, actual in (("inputs", session.get_inputs()), ("outputs", session.get_outputs())):
                listed = entry[kind]
                got = {a.name: list(a.shape) for a in actual}
                if list(got) != list(listed) or any(list(listed[n]) != got[n] for n in listed):
                    raise ModelError(f"{self.spec.graphs[graph]}: graph {kind} {got} do not match the "
                                     f"manifest's {listed}")

    def reset(self) -> None:
        """Start a new sequence: the next frame gets the identity pose (and may have another size)."""
        self._prev: dict[str, np.ndarray] | None = None
        self.preprocess: Preprocessor | None = None
        self.chain.reset()
        self.frames = 0

    def _run(self, graph: Graph, feeds: dict[str, np.ndarray]) -> list[np.ndarray]:
        t0 = time.perf_counter()
        out = self.sessions[graph].run(None, feeds)
        self.times.add(graph.value, time.perf_counter() - t0)
        return out

    def _encode(self, image: np.ndarray) -> dict[str, np.ndarray]:
        """Per-frame work, done once per frame and cached for the next pair."""
        cache = {"image": image}
        if Graph.FLOW_FEATURES in self.sessions:
            cache["features"] = self._run(Graph.FLOW_FEATURES, {"image": image})[0]
        if Graph.DINO in self.sessions:
            cache["tokens"] = self._run(Graph.DINO, {"image": image})[0]
        if self.dis is not None:
            cache["grey"] = grey_u8(image)
        return cache

    def _flow(self, prev: dict, cur: dict) -> np.ndarray:
        if self.dis is not None:
            t0 = time.perf_counter()
            flow = self.dis(prev["grey"], cur["grey"])
            self.times.add("dis_flow", time.perf_counter() - t0)
            return flow
        return self._run(Graph.FLOW, {"image1": prev["image"], "image2": cur["image"],
                                      "features1": prev["features"], "features2": cur["features"]})[0]

    def motion(self, prev: dict, cur: dict) -> tuple[np.ndarray, np.ndarray]:
        """The raw motion (6,) of ``cur`` in ``prev`` and the flow used (1, 2, H, W)."""
        flow = self._flow(prev, cur)
        feeds = {"flow": flow, "intrinsics": self.preprocess.layer}
        if self.spec.configuration is Configuration.FULL:
            feeds.update(tokens_prev=prev["tokens"], tokens=cur["tokens"])
        motion = self._run(Graph.DECODER, feeds)[0]  # (1, 6)
        return motion[0].astype(np.float64), flow

    def track(self, frame: np.ndarray, timestamp: float | None = None, step_length: float | None = None) -> Pose:
        """Add one decoded frame; returns its pose. ``step_length`` (scale mode ``gt``) is the length the
        translation of this step is rescaled to."""
        if self.preprocess is None:
            self.preprocess = Preprocessor(frame.shape[:2], self.spec.input_size, self.intrinsics,
                                           self.distortion, self.resize)
        t0 = time.perf_counter()
        image = self.preprocess(frame, self.bgr)
        self.times.add("preprocess", time.perf_counter() - t0)
        cur = self._encode(image)
        prev, self._prev = self._prev, cur
        ts = float(self.frames if timestamp is None else timestamp)
        self.frames += 1
        if prev is None:
            return Pose(ts, self.chain.pose, None)
        motion, _ = self.motion(prev, cur)
        return Pose(ts, self.chain.step(motion, step_length), motion)
