"""What each graph may compute in reduced precision, decided by measurement (docs/precision.md).

int8: per graph, the operator classes tried, least quantised first. Only the classes onnxruntime has
integer kernels for are candidates (Conv -> QLinearConv, Gemm -> QGemm, MatMul -> MatMulInteger); the
rest of every graph stays fp32. At export each candidate is quantised, compared with fp32 on the
calibration frames and, unless told otherwise, timed against fp32 on the exporting CPU; the fastest
within tolerance is kept, and the fp32 graph where none is faster (``MIN_SPEEDUP``).

- flow_features: Sea-RAFT's fnet is convolutions only.
- flow: convolutions (cnet, motion encoder, heads); then the ConvNeXt blocks' linear layers (Gemm after
  onnxruntime fuses MatMul + Add); then the correlation volume (the only MatMul). The iterative update
  itself (lookup, gathers, the flow it accumulates) is never quantised.
- dino: the ViT's linear layers (Gemm), then the attention products (MatMul); softmax and LayerNorm stay
  fp32 (softmax-heavy attention is where int8 loses most).
- decoder (the pose network): the ResNet, then the linear layers, then the remaining MatMuls; the
  deformable attention's sampling stays fp32.

fp16: the operator types kept in fp32 besides those onnxruntime's converter always keeps, and besides
the coordinate paths that ``export/fp16.py`` finds itself: reductions and normalisations, whose
intermediate values leave fp16's range or precision (ViTs: a decomposed LayerNorm's Pow overflows; the
pose network's L2 normalisations; softmax over many logits).
"""

from __future__ import annotations

from mvoformer.runtime.contract import Graph

INT8_CANDIDATES: dict[Graph, tuple[tuple[str, ...], ...]] = {
    Graph.FLOW_FEATURES: (("Conv",),),
    Graph.FLOW: (("Conv",), ("Conv", "Gemm"), ("Conv", "Gemm", "MatMul")),
    Graph.DINO: (("Gemm",), ("Gemm", "MatMul")),
    Graph.POSE_NETWORK: (("Conv",), ("Conv", "Gemm"), ("Conv", "Gemm", "MatMul")),
}
# The operator types with learned weights: int8's edges are counted in them, fp16's coordinate paths begin
# where one ends (what comes out of a learned layer is a feature, not a coordinate).
LEARNED_OPS = frozenset({"Conv", "ConvTranspose", "Gemm", "MatMul"})
# int8 is kept only where it is at least this much faster than fp32 on the CPU that exports (process CPU
# time of interleaved runs): below it the difference is within what two runs on a shared machine differ by.
MIN_SPEEDUP = 1.05

FP16_KEEP_OPS = ("LayerNormalization", "Softmax", "Pow", "Sqrt", "ReduceMean", "ReduceSum", "ReduceL2", "Exp")
