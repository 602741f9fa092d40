"""onnxruntime execution providers chosen by a short name, with a logged fallback to the CPU."""

from __future__ import annotations

import logging
from enum import Enum

import onnxruntime as ort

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


def create_session(path: str, device: Device | str | list[str] = Device.AUTO, threads: int | None = None
                   ) -> ort.InferenceSession:
    """A session on ``device`` (a name, or a provider list already resolved by ``resolve_providers``)."""
    providers = device if isinstance(device, list) else resolve_providers(device)
    session = ort.InferenceSession(str(path), sess_options=session_options(threads), providers=providers)
    used = session.get_providers()
    if providers[0] not in used:
        log.warning("%s could not be initialised for %s; running on %s", providers[0], path, used[0])
    return session
