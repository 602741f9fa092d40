"""``export_model_dir``: the torch models of an export -> a model directory the runtime can run.

Per graph of the configuration (registry.graph_specs): trace it on the example inputs, check it
(onnx_io), write it with the manifest facts in its metadata, and verify it: ONNX Runtime CPU on the same
inputs must match torch eager within ``registry.TOLERANCES``. The directory is written in a staging
folder beside it and moved in at the end, so a failed export leaves no half model behind.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import torch

from mvoformer.export import manifest as mf
from mvoformer.export import onnx_io
from mvoformer.export.parity import Parity, parity
from mvoformer.export.registry import GraphSpec, graph_specs, make_examples
from mvoformer.export.sources import ExportModels, sha256_file
from mvoformer.models.state_dict import listing
from mvoformer.runtime.contract import GRAPH_FILES, MANIFEST_NAME, Graph
from mvoformer.runtime.providers import Device, create_session

MIN_SIDE = 128
MAX_SIDE = 4096  # 4K frames; beyond, the flow graph's correlation volume alone outgrows any machine's memory
MULTIPLE = 8  # the flow features are at 1/8: the contract's (H/8, W/8) must be whole


class ExportError(ValueError):
    """An export that cannot be done as asked (size, output directory); one line."""


class ParityError(RuntimeError):
    """A graph whose ONNX Runtime outputs differ from torch beyond the tolerance table."""


@dataclass
class GraphReport:
    graph: Graph
    path: Path
    bytes: int
    seconds: float  # trace + checks + save
    parity: dict[str, Parity] = field(default_factory=dict)  # per output; empty without verification


@dataclass
class ExportReport:
    directory: Path
    manifest: Path
    graphs: list[GraphReport]
    notes: list[str]


def check_size(height: int, width: int) -> None:
    for name, side in (("height", height), ("width", width)):
        if not MIN_SIDE <= side <= MAX_SIDE or side % MULTIPLE:
            raise ExportError(f"--{name} {side}: the input size must be a multiple of {MULTIPLE}, "
                              f"from {MIN_SIDE} to {MAX_SIDE}")


def check_output_dir(out: Path, force: bool) -> None:
    """An existing directory must be empty unless ``force`` (then its model files are replaced)."""
    if out.exists() and not out.is_dir():
        raise ExportError(f"--out {out} exists and is not a directory")
    if out.is_dir() and not force:
        present = sorted(p.name for p in out.iterdir())
        if present:
            raise ExportError(f"--out {out} is not empty ({listing(present)}): pass --force to export into it")


def install_model_dir(staging: Path, out: Path) -> None:
    """Move a staged export into ``out``: its manifest and graph files replace the old ones, other files stay."""
    out.mkdir(parents=True, exist_ok=True)
    for name in [MANIFEST_NAME, *GRAPH_FILES.values()]:  # a stale graph of another configuration goes too
        (out / name).unlink(missing_ok=True)
    for item in staging.iterdir():
        item.replace(out / item.name)


def graph_parity(path: Path, module: torch.nn.Module, args: tuple[torch.Tensor, ...], input_names: tuple[str, ...],
                 output_names: tuple[str, ...], threads: int | None = None) -> dict[str, Parity]:
    """ORT CPU (the runtime's own session options) vs torch eager on ``args``: {output name: Parity}."""
    session = create_session(path, Device.CPU, threads=threads)
    actual = session.run(list(output_names), {n: a.numpy() for n, a in zip(input_names, args, strict=True)})
    with torch.no_grad():
        expected = module(*args)
    return {name: parity(a, e.numpy()) for name, a, e in zip(output_names, actual, expected, strict=True)}


def verify_graph(path: Path, module: torch.nn.Module, args: tuple[torch.Tensor, ...], spec: GraphSpec,
                 input_names: tuple[str, ...], output_names: tuple[str, ...]) -> dict[str, Parity]:
    """``graph_parity``; ParityError naming the output beyond its tolerance."""
    result = graph_parity(path, module, args, input_names, output_names)
    for name, p in result.items():
        if not p.within(spec.tolerance(name)):
            raise ParityError(f"{path.name}: output '{name}' differs from torch: {p.describe()} "
                              f"> tolerance {spec.tolerance(name):g}")
    return result


def export_model_dir(models: ExportModels, out: str | Path, height: int = 480, width: int = 640,
                     force: bool = False, verify: bool = True, seed: int = 0,
                     progress: Callable[[GraphReport], None] | None = None) -> ExportReport:
    """Export every graph of ``models`` at ``height`` x ``width`` into ``out`` with its manifest.

    force: write into a non-empty directory (its manifest and graph files are replaced, other files kept).
    verify: run each graph in ONNX Runtime CPU on the example inputs and compare with torch.
    progress: called with each graph's report as soon as it is written.
    """
    out = Path(out)
    check_size(height, width)
    check_output_dir(out, force)
    examples = make_examples(models, height, width, seed)
    facts = mf.model_facts(models, height, width)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        reports, entries = [], {}
        for spec in graph_specs(models.configuration, models.flow_source):
            report, entries[spec.graph.value] = _export_one(spec, models, examples, facts, staging, verify)
            report.path = out / spec.file
            reports.append(report)
            if progress is not None:
                progress(report)
        mf.write_manifest(staging, facts, entries)
        install_model_dir(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return ExportReport(out, out / MANIFEST_NAME, reports, list(models.notes))


def _export_one(spec: GraphSpec, models: ExportModels, examples, facts: dict, staging: Path,
                verify: bool) -> tuple[GraphReport, dict]:
    t0 = time.perf_counter()
    module = spec.build(models).eval()
    args = spec.inputs(examples)
    names_in, names_out = spec.input_names(models.configuration), spec.output_names(models.configuration)
    model, inputs, outputs = onnx_io.export_graph(module, args, names_in, names_out)
    onnx_io.set_metadata(model, mf.metadata_props(facts, spec.graph, inputs, outputs))
    path = staging / spec.file
    onnx_io.save(model, path)
    del model
    seconds = time.perf_counter() - t0
    report = GraphReport(spec.graph, path, path.stat().st_size, seconds)
    if verify:
        report.parity = verify_graph(path, module, args, spec, names_in, names_out)
    return report, mf.graph_entry(spec.file, sha256_file(path), inputs, outputs)
