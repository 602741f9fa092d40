"""A model directory: ``manifest.json`` plus the ONNX graphs it names, checked before any work starts."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mvoformer.runtime.contract import (GRAPH_FILES, MANIFEST_FORMAT, MANIFEST_NAME, MANIFEST_VERSION,
                                        Configuration, FlowSource, Graph, graph_inputs, graph_outputs,
                                        required_graphs)
from mvoformer.runtime.precision import Precision

DEFAULT_MODEL_DIR = Path(__file__).resolve().parent / "assets" / "default"


class ModelError(ValueError):
    """A model directory that cannot be used; the message is one line naming the problem."""


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass(frozen=True)
class ModelSpec:
    path: Path
    manifest: dict
    configuration: Configuration
    flow_source: FlowSource
    input_size: tuple[int, int]  # (height, width) of every graph's image input
    pose_std: np.ndarray  # (6,)
    graphs: dict[Graph, Path]
    precisions: dict[Graph, Precision]  # each graph's numerics (fp32 where the manifest names none)

    @property
    def dis_params(self) -> dict:
        return dict(self.manifest.get("dis") or {})


def _field(manifest: dict, key: str, where: Path):
    if key not in manifest:
        raise ModelError(f"{where}: manifest has no '{key}'")
    return manifest[key]


def load_model_dir(path: str | Path | None = None, verify_hashes: bool = True) -> ModelSpec:
    """Read and check a model directory (the bundled default when ``path`` is None).

    Checks: the manifest parses and is ours; every graph the configuration needs is listed and present;
    each file's sha256 equals the manifest's (a graph replaced after export is refused); its precision,
    where given, is one this runtime knows (a manifest written before precisions existed means fp32).
    """
    root = Path(path) if path is not None else DEFAULT_MODEL_DIR
    if not root.is_dir():
        raise ModelError(f"model directory not found: {root}")
    mpath = root / MANIFEST_NAME
    if not mpath.is_file():
        raise ModelError(f"{root} is not a model directory: no {MANIFEST_NAME} (make one with mvo-export)")
    try:
        manifest = json.loads(mpath.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ModelError(f"{mpath}: not valid JSON ({e})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        raise ModelError(f"{mpath}: not an mvoformer manifest (format is not '{MANIFEST_FORMAT}')")
    if manifest.get("format_version") != MANIFEST_VERSION:
        raise ModelError(f"{mpath}: manifest version {manifest.get('format_version')} is not supported "
                         f"(this mvoformer reads version {MANIFEST_VERSION})")
    try:
        configuration = Configuration(_field(manifest, "configuration", mpath))
        flow_source = FlowSource(_field(manifest, "flow_source", mpath))
    except ValueError as e:
        if isinstance(e, ModelError):
            raise
        raise ModelError(f"{mpath}: {e}") from None
    size = _field(manifest, "input", mpath)
    input_size = (int(size["height"]), int(size["width"]))
    pose_std = np.asarray(_field(manifest, "pose_std", mpath), dtype=np.float64)
    if pose_std.shape != (6,):
        raise ModelError(f"{mpath}: pose_std must have 6 values, has {pose_std.size}")
    listed = _field(manifest, "graphs", mpath)
    graphs: dict[Graph, Path] = {}
    precisions: dict[Graph, Precision] = {}
    for graph in required_graphs(configuration, flow_source):
        entry = listed.get(graph.value)
        if entry is None:
            raise ModelError(f"{mpath}: the {configuration.value} model needs the '{graph.value}' graph, "
                             "the manifest lists none")
        gpath = root / entry.get("file", GRAPH_FILES[graph])
        if not gpath.is_file():
            raise ModelError(f"{root}: graph file {gpath.name} is missing")
        if verify_hashes and entry.get("sha256") != sha256_file(gpath):
            raise ModelError(f"{gpath}: sha256 differs from the manifest's (the file was changed after export)")
        for kind, names in (("inputs", graph_inputs(graph, configuration)),
                            ("outputs", graph_outputs(graph, configuration))):
            if tuple(entry.get(kind, {})) != names:
                raise ModelError(f"{mpath}: graph '{graph.value}' {kind} {tuple(entry.get(kind, {}))} "
                                 f"differ from the contract's {names}")
        graphs[graph] = gpath
        precisions[graph] = _precision(entry, graph, mpath)
    return ModelSpec(root, manifest, configuration, flow_source, input_size, pose_std, graphs, precisions)


def _precision(entry: dict, graph: Graph, where: Path) -> Precision:
    """A graph entry's ``precision.numerics``; fp32 without a ``precision`` field."""
    field = entry.get("precision", {"numerics": Precision.FP32.value})
    value = field.get("numerics") if isinstance(field, dict) else None
    try:
        return Precision(value)
    except ValueError:
        known = ", ".join(p.value for p in Precision)
        raise ModelError(f"{where}: graph '{graph.value}' has precision {value!r}, not one of {known}") from None
