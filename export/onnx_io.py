"""torch module -> one checked, self-contained ONNX file at opset ``contract.OPSET`` (18).

Steps, each for a reason (docs/export.md):
1. ``torch.onnx.export(dynamo=True)`` with the opset pinned, ``external_data=False`` (one file per graph,
   all far below protobuf's 2 GiB) and ``optimize=False``: the default optimiser's pattern rewriter took
   half the export time and only pre-fuses what ORT fuses at session creation.
2. A light clean-up instead: inline functions, fold constants, drop dead nodes, unused opsets,
   duplicate initialisers and the per-node debug metadata.
3. The opset actually written is asserted (the dynamo path may build at another and convert).
4. ``value_info`` is stripped and shapes re-inferred (stale entries make the full check fail), then
   ``onnx.checker.check_model(full_check=True)``.
5. The node set is checked: no GridSample (gather-only sampling), no control flow (If / Loop / Scan:
   the Sea-RAFT iterations are unrolled), no random or dropout op, no custom domain, no local function.
6. Every input and output must have a static shape; ``metadata_props`` are set by the caller.
"""

from __future__ import annotations

import contextlib
import logging
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path

import onnx
import onnx_ir as ir
import onnx_ir.passes.common as passes
import onnxscript.optimizer
import torch
from torch import Tensor, nn

from mvoformer.runtime.contract import OPSET

FORBIDDEN_OPS = frozenset({
    "GridSample",  # every sampler must be Sampler.GATHER
    "If", "Loop", "Scan",  # control flow: static graphs only
    "RandomUniform", "RandomUniformLike", "RandomNormal", "RandomNormalLike", "Multinomial", "Bernoulli",
    "Dropout",  # exported in eval mode: none may remain
})
STANDARD_DOMAINS = frozenset({"", "ai.onnx"})
Shapes = dict[str, list[int]]


class GraphError(RuntimeError):
    """An exported graph that breaks one of our rules (an export bug, not bad input)."""


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """The exporter logs a line per missing optional library and warns per traced module: silence them."""
    loggers = [logging.getLogger(name) for name in ("torch.onnx", "torch.export", "onnxscript", "onnx_ir")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


def trace(module: nn.Module, args: tuple[Tensor, ...], input_names: tuple[str, ...],
          output_names: tuple[str, ...]) -> onnx.ModelProto:
    """Steps 1-2: the dynamo export of ``module(*args)`` at the args' static shapes, lightly cleaned."""
    module.eval()
    with _quiet(), torch.no_grad():
        program = torch.onnx.export(module, args, dynamo=True, opset_version=OPSET, external_data=False,
                                    optimize=False, input_names=list(input_names),
                                    output_names=list(output_names), verbose=False)
        model = program.model
        ir.passes.Sequential(passes.InlinePass(), passes.RemoveUnusedNodesPass())(model)
        onnxscript.optimizer.fold_constants_ir(model)
        ir.passes.Sequential(
            passes.RemoveUnusedNodesPass(), passes.RemoveUnusedFunctionsPass(), passes.RemoveUnusedOpsetsPass(),
            passes.LiftConstantsToInitializersPass(lift_all_constants=True, size_limit=0),
            passes.DeduplicateInitializersPass(), passes.CommonSubexpressionEliminationPass(),
            passes.NameFixPass(),
            # Per-node stack traces and module paths: most of a small graph's bytes, and they name the
            # exporting machine's file paths (the same checkpoint must give the same file anywhere).
            passes.ClearMetadataAndDocStringPass(),
        )(model)
        return ir.to_proto(model)


def check_opset(model: onnx.ModelProto) -> None:
    imports = {entry.domain: entry.version for entry in model.opset_import}
    if imports.get("", imports.get("ai.onnx")) != OPSET:
        raise GraphError(f"the exported graph imports opset {imports}, not {OPSET}")
    extra = sorted(d for d in imports if d not in STANDARD_DOMAINS)
    if extra:
        raise GraphError(f"the exported graph imports non-standard domains {extra}")


def check_ops(model: onnx.ModelProto) -> None:
    """Step 5: forbidden ops, custom domains, local functions, subgraphs."""
    if model.functions:
        raise GraphError(f"the exported graph keeps local functions: {[f.name for f in model.functions]}")
    nodes = list(model.graph.node)
    forbidden = sorted({n.op_type for n in nodes if n.op_type in FORBIDDEN_OPS})
    custom = sorted({f"{n.domain}::{n.op_type}" for n in nodes if n.domain not in STANDARD_DOMAINS})
    subgraphs = sorted({n.op_type for n in nodes for a in n.attribute
                        if a.type in (onnx.AttributeProto.GRAPH, onnx.AttributeProto.GRAPHS)})
    for what, found in (("forbidden ops", forbidden), ("custom-domain ops", custom), ("subgraphs in", subgraphs)):
        if found:
            raise GraphError(f"the exported graph has {what} {', '.join(found)}")


def finalise(model: onnx.ModelProto) -> onnx.ModelProto:
    """Steps 3-5 on a traced model; returns the shape-inferred, checked model."""
    check_opset(model)
    del model.graph.value_info[:]
    model = onnx.shape_inference.infer_shapes(model, check_type=True, strict_mode=True, data_prop=True)
    onnx.checker.check_model(model, full_check=True)
    check_ops(model)
    return model


def _shape(value: onnx.ValueInfoProto, where: str) -> list[int]:
    dims = value.type.tensor_type.shape.dim
    if not all(d.HasField("dim_value") for d in dims):
        raise GraphError(f"{where} '{value.name}' has a dynamic shape {[d.dim_param or d.dim_value for d in dims]}")
    return [int(d.dim_value) for d in dims]


def graph_io(model: onnx.ModelProto) -> tuple[Shapes, Shapes]:
    """({input name: shape}, {output name: shape}) in graph order; every dimension static."""
    initializers = {i.name for i in model.graph.initializer}
    inputs = {v.name: _shape(v, "input") for v in model.graph.input if v.name not in initializers}
    outputs = {v.name: _shape(v, "output") for v in model.graph.output}
    return inputs, outputs


def set_metadata(model: onnx.ModelProto, props: Mapping[str, str]) -> None:
    del model.metadata_props[:]
    for key, value in props.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value


def read_metadata(path: str | Path) -> dict[str, str]:
    """A graph file's ``metadata_props`` (read without its weights)."""
    model = onnx.load(str(path), load_external_data=False)
    return {p.key: p.value for p in model.metadata_props}


def save(model: onnx.ModelProto, path: str | Path) -> None:
    onnx.save_model(model, str(path), save_as_external_data=False)


def export_graph(module: nn.Module, args: tuple[Tensor, ...], input_names: tuple[str, ...],
                 output_names: tuple[str, ...]) -> tuple[onnx.ModelProto, Shapes, Shapes]:
    """Steps 1-5 and the static-shape check: the checked model and its ({input: shape}, {output: shape}),
    whose names must be ``input_names`` / ``output_names`` in that order."""
    model = finalise(trace(module, args, input_names, output_names))
    inputs, outputs = graph_io(model)
    if tuple(inputs) != tuple(input_names) or tuple(outputs) != tuple(output_names):
        raise GraphError(f"the exported graph's inputs {tuple(inputs)} / outputs {tuple(outputs)} are not "
                         f"{input_names} / {output_names}")
    return model, inputs, outputs
