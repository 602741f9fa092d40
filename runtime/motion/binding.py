"""The chained graphs on the device: onnxruntime's I/O binding leaves every output where it was computed.

Without it each graph's outputs come back to host memory and go out again as the next graph's inputs: on
a GPU that is a host round trip per graph (features, tokens and flow twice each per pair). With it a frame
is uploaded once, every graph output is bound to device memory and fed on as it is; what the odometry
reads (the motion, the flow for the back end, the uncertainty) is downloaded once per pair.

`DeviceRunner.run` has the `GraphChain` signature over ``OrtValue``s. The device is ``cuda`` under the
CUDA and TensorRT providers (TensorRT reads CUDA memory); binding works on the CPU provider as well,
which is how the tests run this code without a GPU.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import onnxruntime as ort

from mvoformer.runtime.contract import Graph
from mvoformer.runtime.providers import PROVIDER, Device

GPU_PROVIDERS = (PROVIDER[Device.TENSORRT], PROVIDER[Device.CUDA])


def device_of(providers: Sequence[str]) -> str | None:
    """The device a run on ``providers`` binds to: ``cuda`` when a GPU provider leads, else None (the
    CPU path needs no binding: its outputs are host arrays already)."""
    return "cuda" if providers and providers[0] in GPU_PROVIDERS else None


class DeviceRunner:
    """``run(graph, feeds)`` over ``sessions`` with inputs and outputs as OrtValues on ``device``."""

    def __init__(self, sessions: Mapping[Graph, ort.InferenceSession], device: str, device_id: int = 0) -> None:
        self.sessions = sessions
        self.device, self.device_id = device, device_id
        self.outputs = {g: [o.name for o in s.get_outputs()] for g, s in sessions.items()}

    def upload(self, array: np.ndarray) -> ort.OrtValue:
        return ort.OrtValue.ortvalue_from_numpy(np.ascontiguousarray(array), self.device, self.device_id)

    def run(self, graph: Graph, feeds: Mapping[str, ort.OrtValue | np.ndarray]) -> dict[str, ort.OrtValue]:
        session = self.sessions[graph]
        binding = session.io_binding()
        for name, value in feeds.items():
            binding.bind_ortvalue_input(name, value if isinstance(value, ort.OrtValue) else self.upload(value))
        for name in self.outputs[graph]:
            binding.bind_output(name, self.device, self.device_id)
        session.run_with_iobinding(binding)
        return dict(zip(self.outputs[graph], binding.get_outputs()))
