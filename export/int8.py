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
- The layers at the graph's edges keep fp32 (``edge_layers``): the first learned layer on each path from
  an input (the pose network's first convolution reads the flow, whose uint8 step over a range of tens of
  pixels would be a third of a pixel) and the last before each output (the heads write the motion itself).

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

from mvoformer.export.precision_plan import LEARNED_OPS

SCHEME = ("onnxruntime static quantisation, QDQ; int8 weights per output channel in 7 bits (reduce_range), "
          "uint8 activations per tensor, MinMax calibration; the first and last learned layers and all other "
          "operators fp32")


class _Feeds(CalibrationDataReader):
    def __init__(self, feeds: Sequence[dict[str, np.ndarray]]) -> None:
        self._next = iter(feeds)

    def get_next(self) -> dict[str, np.ndarray] | None:
        return next(self._next, None)


def edge_layers(model: onnx.ModelProto, ops: Sequence[str]) -> list[str]:
    """Names of the nodes of types ``ops`` with no learned layer between them and a graph input, or between
    them and a graph output, on any path: the most learned layers on a path, not the fewest, so that a
    residual stream (which reaches every block without passing a learned layer) does not make every
    block an edge. ``model.graph.node`` is topologically sorted, as the ONNX standard requires."""
    before: dict[str, int] = {}  # tensor -> most learned layers on a path from an input
    first = set()
    for node in model.graph.node:
        depth = max((before.get(i, 0) for i in node.input if i), default=0)
        if node.op_type in ops and depth == 0:
            first.add(node.name)
        for out in node.output:
            before[out] = depth + (node.op_type in LEARNED_OPS)
    after: dict[str, int] = {o.name: 0 for o in model.graph.output}  # tensor -> most learned layers to an output
    last = set()
    for node in reversed(model.graph.node):
        reach = [after[o] for o in node.output if o in after]
        if not reach:
            continue
        depth = max(reach)
        if node.op_type in ops and depth == 0:
            last.add(node.name)
        for i in node.input:
            after[i] = max(after.get(i, 0), depth + (node.op_type in LEARNED_OPS))
    return sorted(first | last)


def quantize(source: Path, target: Path, feeds: Sequence[dict[str, np.ndarray]], ops: Sequence[str]) -> None:
    """Quantise the graph ``source`` into ``target``, calibrated on ``feeds`` (its inputs on real frames).
    The quantiser imports every opset it knows (ai.onnx.ml, com.microsoft, ...); those no node uses go."""
    with tempfile.TemporaryDirectory(prefix="mvoformer-int8-") as tmp:
        prepared = Path(tmp) / "prepared.onnx"
        quant_pre_process(str(source), str(prepared), skip_symbolic_shape=True)
        edges = edge_layers(onnx.load(str(prepared), load_external_data=False), ops)
        quantize_static(str(prepared), str(target), _Feeds(feeds), quant_format=QuantFormat.QDQ, per_channel=True,
                        reduce_range=True, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                        op_types_to_quantize=list(ops), nodes_to_exclude=edges,
                        calibrate_method=CalibrationMethod.MinMax)
    model = onnx.load(str(target))
    used = {n.domain for n in model.graph.node}
    kept = [o for o in model.opset_import if o.domain in used or o.domain in ("", "ai.onnx")]
    del model.opset_import[:]
    model.opset_import.extend(kept)
    onnx.save_model(model, str(target))
