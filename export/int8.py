"""fp32 graph -> int8 graph: onnxruntime's static quantisation, calibrated on real frames.

The scheme (``SCHEME``, recorded in the manifest) and why:

- QDQ format: Quantize/DequantizeLinear pairs around each quantised operator, standard ONNX, so every
  execution provider reads it (CPU fuses them into QLinearConv / QGemm / MatMulInteger kernels,
  TensorRT builds int8 layers from the scales). Inputs and outputs stay float32: the chain is unchanged.
- Weights int8, per output channel; activations uint8, per tensor, ranges from MinMax calibration.
- Weights in 7 bits (``reduce_range``): x86 CPUs without VNNI multiply uint8 by int8 with ``vpmaddubsw``,
  whose int16 sums saturate with 8-bit weights. Measured on an AVX2 EPYC (flow_features, 480x640): 12.6 %
  deviation from fp32 with 8-bit weights, 3.9 % with 7-bit ones, at the same speed.
- Only the operator types asked for (``export.precision_plan``) are quantised; every other node (softmax,
  layer norms, the gathers and their coordinate arithmetic, elementwise ops) keeps fp32.

``quant_pre_process`` runs first (onnxruntime's basic graph optimisations: batch norms folded into their
convolutions, MatMul + Add fused into Gemm), so that calibration sees the layers the kernels compute.
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import onnx
from onnxruntime.quantization import (CalibrationDataReader, CalibrationMethod, QuantFormat, QuantType,
                                      quantize_static)
from onnxruntime.quantization.shape_inference import quant_pre_process

SCHEME = ("onnxruntime static quantisation, QDQ; int8 weights per output channel in 7 bits (reduce_range), "
          "uint8 activations per tensor, MinMax calibration; other operators fp32")


class _Feeds(CalibrationDataReader):
    def __init__(self, feeds: Sequence[dict[str, np.ndarray]]) -> None:
        self._next = iter(feeds)

    def get_next(self) -> dict[str, np.ndarray] | None:
        return next(self._next, None)


def quantize(source: Path, target: Path, feeds: Sequence[dict[str, np.ndarray]], ops: Sequence[str]) -> None:
    """Quantise the graph ``source`` into ``target``, calibrated on ``feeds`` (its inputs on real frames).
    The quantiser imports every opset it knows (ai.onnx.ml, com.microsoft, ...); those no node uses go."""
    with tempfile.TemporaryDirectory(prefix="mvoformer-int8-") as tmp:
        prepared = Path(tmp) / "prepared.onnx"
        quant_pre_process(str(source), str(prepared), skip_symbolic_shape=True)
        quantize_static(str(prepared), str(target), _Feeds(feeds), quant_format=QuantFormat.QDQ, per_channel=True,
                        reduce_range=True, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                        op_types_to_quantize=list(ops), calibrate_method=CalibrationMethod.MinMax)
    model = onnx.load(str(target))
    used = {n.domain for n in model.graph.node}
    kept = [o for o in model.opset_import if o.domain in used or o.domain in ("", "ai.onnx")]
    del model.opset_import[:]
    model.opset_import.extend(kept)
    onnx.save_model(model, str(target))
