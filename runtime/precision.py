"""The numerics of a graph (manifest ``graphs.<name>.precision.numerics``) and where each can run.

fp32 runs everywhere. int8 graphs are static QDQ graphs (float32 inputs and outputs, Quantize /
DequantizeLinear around the quantised ops): every execution provider runs them, fused to integer
kernels where it has them. fp16 graphs keep float32 inputs and outputs but compute in half precision
inside; they are meant for GPU providers: onnxruntime's CPU provider has no fp16 kernels for most of
their ops (on x86 none for Conv or Gemm), so a CPU-only provider list is refused up front rather than
failing at session creation or running a graph nobody measured.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from enum import Enum


class Precision(str, Enum):
    FP32 = "fp32"
    FP16 = "fp16"
    INT8 = "int8"


# The providers that run fp16 graphs as exported (benchmarks/gpu_check.sh measures them on a GPU machine).
FP16_PROVIDERS = ("TensorrtExecutionProvider", "CUDAExecutionProvider")


class PrecisionError(ValueError):
    """Graphs whose precision the providers of this run cannot execute; one line."""


def check_providers(precisions: Mapping[str, Precision], providers: Sequence[str]) -> None:
    """Refuse fp16 graphs unless a provider that runs them leads the list (``providers`` in priority order;
    ``precisions``: graph file name -> its precision)."""
    half = sorted(name for name, p in precisions.items() if Precision(p) is Precision.FP16)
    if half and (not providers or providers[0] not in FP16_PROVIDERS):
        raise PrecisionError(f"{', '.join(half)} {'is' if len(half) == 1 else 'are'} fp16, which needs a GPU "
                             f"provider ({', '.join(FP16_PROVIDERS)}); this run has {', '.join(providers)}: "
                             "use --device cuda|tensorrt with onnxruntime-gpu, or the fp32 or int8 model")
