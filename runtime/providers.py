"""onnxruntime execution providers chosen by a short name, with a logged fallback to the CPU, and the
options each accelerator gets for a graph of a given precision.

TensorRT builds an engine per graph at session creation (minutes for the full model); its engines and
timing caches go to ``cache_dir() / "tensorrt"`` so that the second run loads them instead, and its fp16
and int8 modes follow the graph's precision (an fp16 graph builds an fp16 engine, a QDQ int8 graph an
engine from its own scales; fp32 stays fp32, the numbers the parity tests compare). OpenVINO caches its
compiled models beside them. ``MVOFORMER_CACHE`` moves the cache (default ``~/.cache/mvoformer``).
"""

from __future__ import annotations

import logging
import os
from enum import Enum
from pathlib import Path

import onnxruntime as ort

from mvoformer.runtime.precision import Precision

log = logging.getLogger("mvoformer")


class Device(str, Enum):
    AUTO = "auto"
    CPU = "cpu"
    CUDA = "cuda"
    TENSORRT = "tensorrt"
    COREML = "coreml"
    OPENVINO = "openvino"


PROVIDER = {
    Device.CPU: "CPUExecutionProvider",
    Device.CUDA: "CUDAExecutionProvider",
    Device.TENSORRT: "TensorrtExecutionProvider",
    Device.COREML: "CoreMLExecutionProvider",
    Device.OPENVINO: "OpenVINOExecutionProvider",
}
# `auto` prefers accelerators that need no engine build at start-up; TensorRT only when asked for.
AUTO_ORDER = (Device.CUDA, Device.COREML, Device.OPENVINO, Device.CPU)


def resolve_providers(device: Device | str) -> list[str]:
    """The provider priority list for ``device`` among those this onnxruntime build offers.

    An accelerator that is absent falls back to the CPU with a warning naming what is installed
    (the CPU and GPU wheels install the same module, so a CPU wheel is the usual cause).
    """
    device = Device(device)
    available = ort.get_available_providers()
    if device is Device.AUTO:
        chosen = [PROVIDER[d] for d in AUTO_ORDER if PROVIDER[d] in available]
        return chosen if chosen[-1] == PROVIDER[Device.CPU] else chosen + [PROVIDER[Device.CPU]]
    wanted = PROVIDER[device]
    if wanted in available:
        chain = [wanted]
        if device is Device.TENSORRT and PROVIDER[Device.CUDA] in available:
            chain.append(PROVIDER[Device.CUDA])  # TensorRT hands unsupported nodes to CUDA
        return chain + ([PROVIDER[Device.CPU]] if wanted != PROVIDER[Device.CPU] else [])
    log.warning("device '%s' asked for, but this onnxruntime (%s) offers only %s: running on the CPU "
                "(install onnxruntime-gpu / -openvino for accelerators)", device.value, ort.__version__,
                ", ".join(available))
    return [PROVIDER[Device.CPU]]


def cache_dir() -> Path:
    """Where accelerators keep what they build (engines, compiled models) between runs."""
    if os.environ.get("MVOFORMER_CACHE"):
        return Path(os.environ["MVOFORMER_CACHE"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mvoformer"


def provider_options(providers: list[str], precision: Precision | str = Precision.FP32) -> list:
    """``providers`` as onnxruntime takes them for one graph of ``precision``: (name, options) pairs for
    the accelerators with options (see the module docstring), plain names for the others."""
    precision = Precision(precision)
    out: list = []
    for name in providers:
        if name == PROVIDER[Device.TENSORRT]:
            engines = cache_dir() / "tensorrt"
            engines.mkdir(parents=True, exist_ok=True)
            out.append((name, {"trt_engine_cache_enable": "True", "trt_engine_cache_path": str(engines),
                               "trt_timing_cache_enable": "True", "trt_timing_cache_path": str(engines),
                               "trt_fp16_enable": str(precision is Precision.FP16),
                               "trt_int8_enable": str(precision is Precision.INT8)}))
        elif name == PROVIDER[Device.OPENVINO]:
            compiled = cache_dir() / "openvino"
            compiled.mkdir(parents=True, exist_ok=True)
            out.append((name, {"cache_dir": str(compiled)}))
        else:
            out.append(name)
    return out


def session_options(threads: int | None) -> ort.SessionOptions:
    """One options object for every session of a pipeline: the sessions run one after another, so they
    share an explicit thread count instead of each sizing its own pool, and do not spin between runs."""
    opts = ort.SessionOptions()
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    if threads:
        opts.intra_op_num_threads = int(threads)
    opts.inter_op_num_threads = 1
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    opts.log_severity_level = 3
    return opts


def create_session(path: str, device: Device | str | list[str] = Device.AUTO, threads: int | None = None,
                   precision: Precision | str = Precision.FP32) -> ort.InferenceSession:
    """A session on ``device`` (a name, or a provider list already resolved by ``resolve_providers``) for a
    graph of ``precision`` (the accelerators' options, ``provider_options``)."""
    providers = device if isinstance(device, list) else resolve_providers(device)
    session = ort.InferenceSession(str(path), sess_options=session_options(threads),
                                   providers=provider_options(providers, precision))
    used = session.get_providers()
    if providers[0] not in used:
        log.warning("%s could not be initialised for %s; running on %s", providers[0], path, used[0])
    return session
