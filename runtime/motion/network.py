"""The network as a motion source: a model directory's ONNX graphs on onnxruntime, chained by `GraphChain`.

Frame t's flow features and DINO tokens are computed when t arrives and reused when t+1 does; the flow
graph (or OpenCV's DIS, for DIS models) gives the flow t-1 -> t; the pose network gives the motion of t in
t-1 (NED frame, already times pose_std) and, in the full configuration, its uncertainty map.

On a GPU provider (CUDA, TensorRT) the graphs are chained through I/O binding (`binding.DeviceRunner`):
frames are uploaded once and every tensor stays on the device from graph to graph. On the CPU they are
plain ``session.run`` calls on host arrays. Each graph's session gets its precision's provider options,
and a model whose graphs' precision the providers cannot run (fp16 on the CPU) is refused up front.
"""

from __future__ import annotations

import functools
import os

import numpy as np

from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.contract import FlowSource, Graph
from mvoformer.runtime.dis_flow import DISFlow, DISParams, grey_u8
from mvoformer.runtime.graph_chain import GraphChain
from mvoformer.runtime.model_dir import ModelError, ModelSpec
from mvoformer.runtime.motion import PairMotion, StageTimes
from mvoformer.runtime.motion.binding import DeviceRunner, device_of
from mvoformer.runtime.precision import Precision, PrecisionError, check_providers
from mvoformer.runtime.providers import Device, create_session, resolve_providers


def _ort_load_failures() -> tuple[type[BaseException], ...]:
    """onnxruntime's own errors for a graph file it cannot load (truncated, foreign, unsupported)."""
    from onnxruntime.capi import onnxruntime_pybind11_state as ort_errors

    names = ("Fail", "InvalidArgument", "InvalidProtobuf", "InvalidGraph", "NoSuchFile", "NotImplemented",
             "RuntimeException")
    return tuple(getattr(ort_errors, name) for name in names if hasattr(ort_errors, name))


def open_sessions(spec: ModelSpec, device: Device | str, threads: int | None) -> dict:
    """{Graph: InferenceSession} of every graph, each checked against the manifest; graphs of a precision
    the providers cannot run and onnxruntime's load failures become a one-line `ModelError`."""
    providers = resolve_providers(device)  # resolved once: one fallback warning per pipeline
    _check_precisions(spec, providers)
    try:
        sessions = {g: _session(str(p), _version(p), tuple(providers), threads, spec.precisions[g])
                    for g, p in spec.graphs.items()}
    except _ort_load_failures() as error:
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise ModelError(f"{spec.path}: onnxruntime cannot load the model: {first}") from None
    for graph, session in sessions.items():
        _check_session(spec, graph, session)
    _check_precisions(spec, next(iter(sessions.values())).get_providers())  # a GPU that failed to start
    return sessions


def _check_precisions(spec: ModelSpec, providers: list[str]) -> None:
    try:
        check_providers({spec.graphs[g].name: p for g, p in spec.precisions.items()}, providers)
    except PrecisionError as error:
        raise ModelError(f"{spec.path}: {error}") from None


def _version(path) -> tuple[int, int, int]:
    """What tells a rewritten or replaced graph file from the one a session was opened on."""
    stat = os.stat(path)
    return stat.st_ino, stat.st_size, stat.st_mtime_ns


@functools.lru_cache(maxsize=8)
def _session(path: str, version: tuple[int, int, int], providers: tuple[str, ...], threads: int | None,
             precision: Precision):
    """One session per graph file (as it is now), providers, thread count and precision in a process: a
    process that runs many sequences (mvo-batch's workers) opens each graph once, which takes about a
    second. Sessions hold no state between runs, so pipelines may share them."""
    return create_session(path, list(providers), threads, precision)


def _check_session(spec: ModelSpec, graph: Graph, session) -> None:
    """A graph's real inputs and outputs must be the manifest's (a swapped file is refused here)."""
    entry = spec.manifest["graphs"][graph.value]
    for kind, actual in (("inputs", session.get_inputs()), ("outputs", session.get_outputs())):
        listed = entry[kind]
        got = {a.name: list(a.shape) for a in actual}
        if list(got) != list(listed) or any(list(listed[n]) != got[n] for n in listed):
            raise ModelError(f"{spec.graphs[graph]}: graph {kind} {got} do not match the manifest's {listed}")


class NetworkMotion:
    """The exported network of ``spec`` as a `MotionSource`, on ``device`` with ``threads`` per graph.

    ``bind``: the device the graphs are chained on through I/O binding (``"cuda"``, or ``"cpu"`` to run
    that path on the CPU provider); None picks it from the providers (`binding.device_of`).
    """

    def __init__(self, spec: ModelSpec, device: Device | str = Device.AUTO, threads: int | None = None,
                 bind: str | None = None) -> None:
        self.spec = spec
        self.input_size = spec.input_size
        self.times = StageTimes()
        self.sessions = open_sessions(spec, device, threads)
        self._outputs = {g: [o.name for o in s.get_outputs()] for g, s in self.sessions.items()}
        bind = bind or device_of(self.providers)
        self.device = None if bind is None else DeviceRunner(self.sessions, bind)
        self.chain = GraphChain(self.sessions, spec.configuration, self._run if self.device is None else self._run_bound)
        self.dis = DISFlow(DISParams.from_manifest(spec.dis_params)) if spec.flow_source is FlowSource.DIS else None
        self._layer: tuple[np.ndarray, object] | None = None  # (host intrinsics layer, its device copy)

    @property
    def providers(self) -> list[str]:
        return next(iter(self.sessions.values())).get_providers()

    def _run(self, graph: Graph, feeds: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        with self.times.timed(graph.value):
            outputs = self.sessions[graph].run(None, feeds)
        return dict(zip(self._outputs[graph], outputs))

    def _run_bound(self, graph: Graph, feeds: dict) -> dict:
        with self.times.timed(graph.value):
            return self.device.run(graph, feeds)

    def encode(self, image: np.ndarray) -> dict:
        cache = self.chain.encode(image if self.device is None else self.device.upload(image))
        if self.dis is not None:
            cache["grey"] = grey_u8(image)  # (H, W) uint8
        return cache

    def pair(self, prev: dict, cur: dict, layer: np.ndarray, intrinsics: Intrinsics) -> PairMotion:
        if self.device is None:
            return self._pair_host(prev, cur, layer)
        if self.dis is not None:
            with self.times.timed("dis_flow"):
                host_flow = self.dis(prev["grey"], cur["grey"])  # (1, 2, H, W)
            flow = self.device.upload(host_flow)
        else:
            flow = self.chain.flow(prev, cur)
            host_flow = None
        if self._layer is None or self._layer[0] is not layer:  # one upload per preprocessor, not per pair
            self._layer = (layer, self.device.upload(layer))
        out = self.chain.pose(prev, cur, flow, self._layer[1])
        uncertainty = out.get("uncertainty")
        return PairMotion(out["motion"].numpy()[0].astype(np.float64),
                          flow.numpy() if host_flow is None else host_flow,
                          uncertainty=None if uncertainty is None else uncertainty.numpy())

    def _pair_host(self, prev: dict, cur: dict, layer: np.ndarray) -> PairMotion:
        if self.dis is not None:
            with self.times.timed("dis_flow"):
                flow = self.dis(prev["grey"], cur["grey"])  # (1, 2, H, W)
        else:
            flow = self.chain.flow(prev, cur)
        out = self.chain.pose(prev, cur, flow, layer)
        return PairMotion(out["motion"][0].astype(np.float64), flow, uncertainty=out.get("uncertainty"))
