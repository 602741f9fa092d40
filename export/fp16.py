"""fp32 graph -> fp16 graph for GPU providers, and the CPU emulation that measures what fp16 does to it.

``to_fp16`` is onnxruntime's converter (``onnxruntime.transformers.float16``) with float32 inputs and
outputs kept (the runtime feeds and reads float32; the chain is unchanged) and two sets of nodes kept in
float32, each for a reason:

- ``keep_ops``, operator types (``export.precision_plan``): reductions and normalisations whose
  intermediate values leave fp16's range (a decomposed LayerNorm's ``Pow`` overflows above |x| = 256,
  a ``ReduceSum`` of many terms loses the small ones);
- the coordinate paths, found here: every node whose value becomes a gather index (through ``Floor`` or a
  cast to an integer type), back to the learned layer that predicts it. A pixel coordinate near 640 has
  a resolution of 0.5 in fp16, which would make the bilinear weights of the deformable attention and the
  correlation lookup meaningless; the flow that Sea-RAFT accumulates over its iterations is on this path.

``emulate`` turns an fp16 graph back into an fp32 graph that rounds every value the fp16 graph stores in
fp16 to fp16 after the node computing it: fp16 storage between operators, fp32 arithmetic inside them,
which is what CUDA's fp16 kernels do (they accumulate in fp32). onnxruntime's CPU provider cannot run
most fp16 kernels, so this is how the deviation of an fp16 graph is measured without a GPU; the GPU run
itself is checked by ``benchmarks/gpu_check.sh``.
"""

from __future__ import annotations

from collections.abc import Iterable

import onnx
from onnx import TensorProto, helper, numpy_helper
from onnxruntime.transformers import float16

from mvoformer.export.precision_plan import LEARNED_OPS  # where a coordinate path begins

INTEGER_TYPES = frozenset({TensorProto.INT64, TensorProto.INT32, TensorProto.INT16, TensorProto.INT8,
                           TensorProto.UINT8, TensorProto.UINT16, TensorProto.UINT32, TensorProto.UINT64})
TO_INDEX = frozenset({"Floor", "Ceil", "Round"})


def coordinate_nodes(model: onnx.ModelProto) -> set[str]:
    """Names of the nodes on a coordinate path (see the module docstring), the index casts included."""
    producer = {out: node for node in model.graph.node for out in node.output}
    starts = [n for n in model.graph.node if n.op_type in TO_INDEX or (
        n.op_type == "Cast" and any(a.name == "to" and a.i in INTEGER_TYPES for a in n.attribute))]
    marked: set[str] = set()
    stack = list(starts)
    while stack:
        node = stack.pop()
        if node.name in marked or node.op_type in LEARNED_OPS:
            continue
        marked.add(node.name)
        stack.extend(producer[i] for i in node.input if i in producer)
    return marked


def to_fp16(model: onnx.ModelProto, keep_ops: Iterable[str]) -> onnx.ModelProto:
    """The fp16 graph of ``model`` (every node named; see the module docstring for what stays fp32)."""
    named = _with_node_names(model)
    return float16.convert_float_to_float16(
        named, keep_io_types=True, op_block_list=sorted(set(float16.DEFAULT_OP_BLOCK_LIST) | set(keep_ops)),
        node_block_list=sorted(coordinate_nodes(named)))


def emulate(fp16_model: onnx.ModelProto) -> onnx.ModelProto:
    """An fp32 graph computing what ``fp16_model`` computes with fp32 arithmetic and fp16 storage."""
    model = onnx.shape_inference.infer_shapes(fp16_model)
    half = {v.name for v in [*model.graph.value_info, *model.graph.output, *model.graph.input]
            if v.type.tensor_type.elem_type == TensorProto.FLOAT16}
    for init in model.graph.initializer:
        if init.data_type == TensorProto.FLOAT16:  # fp16 values are exact in fp32
            init.CopyFrom(numpy_helper.from_array(numpy_helper.to_array(init).astype("float32"), init.name))
            half.discard(init.name)
    nodes = []
    for node in model.graph.node:
        for attr in node.attribute:
            if attr.name == "to" and attr.i == TensorProto.FLOAT16:
                attr.i = TensorProto.FLOAT
            if attr.type == onnx.AttributeProto.TENSOR and attr.t.data_type == TensorProto.FLOAT16:
                attr.t.CopyFrom(numpy_helper.from_array(numpy_helper.to_array(attr.t).astype("float32")))
        rounded = []
        for i, out in enumerate(node.output):
            if out in half:
                raw = f"{out}__fp32"
                node.output[i] = raw
                rounded += [helper.make_node("Cast", [raw], [f"{out}__fp16"], to=TensorProto.FLOAT16),
                            helper.make_node("Cast", [f"{out}__fp16"], [out], to=TensorProto.FLOAT)]
        nodes += [node, *rounded]
    del model.graph.node[:]
    model.graph.node.extend(nodes)
    del model.graph.value_info[:]
    return model


def _with_node_names(model: onnx.ModelProto) -> onnx.ModelProto:
    """A copy whose every node has a unique name (node block lists name nodes)."""
    out = onnx.ModelProto()
    out.CopyFrom(model)
    seen: set[str] = set()
    for i, node in enumerate(out.graph.node):
        if not node.name or node.name in seen:
            node.name = f"{node.op_type}_{i}"
        seen.add(node.name)
    return out
