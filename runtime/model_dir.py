"""A model directory: ``manifest.json`` plus the ONNX graphs it names, checked before any work starts.

A model directory is untrusted input, like any file a user passes. The manifest is validated field by
field (one line naming the field); its graph files must be plain files inside the directory (a name, no
folder, no link: a manifest cannot make the runtime read or hash anything elsewhere); each graph's sha256
must be the manifest's, and each graph's own ``metadata_props`` (written by mvo-export) must name the
graph role, the configuration, the input size and the source checkpoints' hashes the manifest names, so
another valid graph with the same tensor names, put in with its hash, is refused too.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mvoformer.runtime.contract import (GRAPH_FILES, MANIFEST_FORMAT, MANIFEST_NAME, MANIFEST_VERSION,
                                        Configuration, FlowSource, Graph, graph_inputs, graph_outputs,
                                        required_graphs)
from mvoformer.runtime.dis_flow import PRESETS as DIS_PRESETS
from mvoformer.runtime.onnx_metadata import OnnxFormatError, read_metadata_props
from mvoformer.runtime.precision import Precision

DEFAULT_MODEL_DIR = Path(__file__).resolve().parent / "assets" / "default"
MAX_MANIFEST_BYTES = 1 << 20  # a manifest is a few kB; anything far larger is not one
FULL_SIZE_INPUTS = ("image", "image1", "image2", "flow", "intrinsics")  # (1, C, H, W) at the input size
METADATA_FACTS = ("configuration", "input", "checkpoints")  # each graph's metadata_props must equal the manifest's
DIS_INTEGERS = ("finest_scale", "variational_iterations")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")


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
    def files(self) -> tuple[Path, ...]:
        """Every file the runtime reads from the directory: the manifest and the graphs."""
        return (self.path / MANIFEST_NAME, *self.graphs.values())

    @property
    def dis_params(self) -> dict:
        return dict(self.manifest.get("dis") or {})


def _is_count(value: object, minimum: int = 1) -> bool:
    """An int of at least ``minimum`` (JSON's true is an int to Python, not a count)."""
    return isinstance(value, int) and not isinstance(value, bool) and value >= minimum


class _Manifest:
    """The parsed manifest and the one-line error of each field (``where``: the file, for messages)."""

    def __init__(self, data: dict, where: Path):
        self.data, self.where = data, where

    def error(self, field: str, problem: str) -> ModelError:
        return ModelError(f"{self.where}: '{field}' {problem}")

    def get(self, key: str, kind: type | tuple[type, ...], what: str):
        if key not in self.data:
            raise ModelError(f"{self.where}: manifest has no '{key}'")
        value = self.data[key]
        if not isinstance(value, kind) or isinstance(value, bool):
            raise self.error(key, f"must be {what}, got {json.dumps(value)[:60]}")
        return value

    def choice(self, key: str, enum: type):
        value = self.get(key, str, "a string")
        try:
            return enum(value)
        except ValueError:
            raise self.error(key, f"is '{value}', not one of {', '.join(e.value for e in enum)}") from None

    def input_size(self) -> tuple[int, int]:
        size = self.get("input", dict, "an object {\"height\": H, \"width\": W, ...}")
        if not (_is_count(size.get("height")) and _is_count(size.get("width"))):
            raise self.error("input", f"needs positive integer height and width, got {json.dumps(size)[:80]}")
        return size["height"], size["width"]

    def pose_std(self) -> np.ndarray:
        values = self.get("pose_std", list, "a list of 6 numbers")
        if len(values) != 6 or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                       and math.isfinite(v) and v > 0 for v in values):
            raise self.error("pose_std", f"must be 6 positive numbers, got {json.dumps(values)[:80]}")
        return np.asarray(values, dtype=np.float64)

    def dis(self) -> None:
        """The DIS parameters of a DIS model: a preset OpenCV has and counts (or null) for the overrides."""
        params = self.data.get("dis")
        if params is None:
            return
        if not isinstance(params, dict):
            raise self.error("dis", f"must be an object or null, got {json.dumps(params)[:60]}")
        if params.get("preset", "medium") not in DIS_PRESETS:
            raise self.error("dis", f"preset must be one of {', '.join(DIS_PRESETS)}, got {params.get('preset')!r}")
        for key in DIS_INTEGERS:
            value = params.get(key)
            if value is not None and not _is_count(value, 0):
                raise self.error("dis", f"{key} must be a whole number or null, got {json.dumps(value)}")


def _plain_file(root: Path, name: object, graph: Graph, where: Path) -> Path:
    """``root / name`` when ``name`` is a file name (no folder, no link) of a regular file in ``root``."""
    if not isinstance(name, str) or not name or name in (".", "..") or Path(name).name != name or "\\" in name:
        raise ModelError(f"{where}: graph '{graph.value}' file must be a file name inside the model directory, "
                         f"got {json.dumps(name)[:80]}")
    path = root / name
    try:
        mode = os.lstat(path).st_mode
    except OSError:
        raise ModelError(f"{root}: graph file {name} is missing") from None
    if not stat.S_ISREG(mode):
        raise ModelError(f"{path}: a graph file must be a plain file in the model directory, not a "
                         f"{'link' if stat.S_ISLNK(mode) else 'folder' if stat.S_ISDIR(mode) else 'special file'}")
    return path


def _shapes(entry: dict, kind: str, graph: Graph, where: Path) -> dict[str, list[int]]:
    shapes = entry.get(kind)
    if not isinstance(shapes, dict) or not all(
            isinstance(s, list) and s and all(_is_count(d) for d in s) for s in shapes.values()):
        raise ModelError(f"{where}: graph '{graph.value}' {kind} must map names to shapes of positive "
                         f"integers, got {json.dumps(shapes)[:80]}")
    return shapes


def _check_entry(entry: object, graph: Graph, configuration: Configuration, size: tuple[int, int],
                 where: Path) -> dict:
    if not isinstance(entry, dict):
        raise ModelError(f"{where}: graph '{graph.value}' must be an object, got {json.dumps(entry)[:60]}")
    if not isinstance(entry.get("sha256"), str) or not _SHA256.match(entry["sha256"]):
        raise ModelError(f"{where}: graph '{graph.value}' sha256 must be 64 hex digits, got "
                         f"{json.dumps(entry.get('sha256'))[:80]}")
    for kind, names in (("inputs", graph_inputs(graph, configuration)),
                        ("outputs", graph_outputs(graph, configuration))):
        shapes = _shapes(entry, kind, graph, where)
        if tuple(shapes) != names:
            raise ModelError(f"{where}: graph '{graph.value}' {kind} {tuple(shapes)} differ from the contract's {names}")
    for name, shape in entry["inputs"].items():
        if name in FULL_SIZE_INPUTS and (len(shape) != 4 or tuple(shape[2:]) != size):
            raise ModelError(f"{where}: graph '{graph.value}' input '{name}' {shape} does not match the manifest's "
                             f"input size {size[0]}x{size[1]}")
    return entry


def _check_metadata(path: Path, graph: Graph, manifest: dict) -> None:
    """The graph's own metadata_props must name its role and the manifest's configuration, input size and
    source hashes (a graph from another export, renamed and re-hashed into the manifest, is refused)."""
    try:
        props = read_metadata_props(path)
    except OnnxFormatError as error:
        raise ModelError(f"{path}: not an ONNX file ({error})") from None
    if not props:
        raise ModelError(f"{path}: the graph has no metadata_props: not a graph written by mvo-export")
    if props.get("graph") != graph.value:
        raise ModelError(f"{path}: its metadata names it graph {props.get('graph')!r}, the manifest lists it as "
                         f"'{graph.value}' (not this export's graph)")
    for key in METADATA_FACTS:
        try:
            value = json.loads(props[key]) if key != "configuration" else props[key]
        except (KeyError, json.JSONDecodeError):
            value = None
        if value != manifest.get(key):
            raise ModelError(f"{path}: its metadata's '{key}' differs from the manifest's (a graph of another "
                             "export)")


def _read_manifest(root: Path) -> _Manifest:
    mpath = root / MANIFEST_NAME
    try:
        st = os.lstat(mpath)
    except OSError:
        raise ModelError(f"{root} is not a model directory: no {MANIFEST_NAME} (make one with mvo-export)") from None
    if not stat.S_ISREG(st.st_mode):
        raise ModelError(f"{mpath}: the manifest must be a plain file in the model directory")
    if st.st_size > MAX_MANIFEST_BYTES:
        raise ModelError(f"{mpath}: {st.st_size} bytes is no manifest (a few kB)")
    try:
        data = json.loads(mpath.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
        raise ModelError(f"{mpath}: not valid JSON ({' '.join(str(e).split())[:100]})") from None
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
        raise ModelError(f"{mpath}: not an mvoformer manifest (format is not '{MANIFEST_FORMAT}')")
    if data.get("format_version") != MANIFEST_VERSION:
        raise ModelError(f"{mpath}: manifest version {json.dumps(data.get('format_version'))[:20]} is not "
                         f"supported (this mvoformer reads version {MANIFEST_VERSION})")
    return _Manifest(data, mpath)


def load_model_dir(path: str | Path | None = None, verify_hashes: bool = True) -> ModelSpec:
    """Read and check a model directory (the bundled default when ``path`` is None).

    Checks (module docstring): the manifest parses, is ours and each field it needs is well formed; every
    graph the configuration needs is listed, a plain file inside the directory, hashed as listed and
    carrying metadata that agrees with the manifest; its precision, where given, is one this runtime knows
    (a manifest written before precisions existed means fp32).
    """
    root = Path(path) if path is not None else DEFAULT_MODEL_DIR
    if not root.is_dir():
        raise ModelError(f"model directory not found: {root}")
    m = _read_manifest(root)
    configuration = m.choice("configuration", Configuration)
    flow_source = m.choice("flow_source", FlowSource)
    input_size = m.input_size()
    pose_std = m.pose_std()
    if flow_source is FlowSource.DIS:
        m.dis()
    if "checkpoints" in m.data and not isinstance(m.data["checkpoints"], (dict, type(None))):
        raise m.error("checkpoints", "must be an object")
    listed = m.get("graphs", dict, "an object {graph name: entry}")
    graphs: dict[Graph, Path] = {}
    precisions: dict[Graph, Precision] = {}
    for graph in required_graphs(configuration, flow_source):
        if graph.value not in listed:
            raise ModelError(f"{m.where}: the {configuration.value} model needs the '{graph.value}' graph, "
                             "the manifest lists none")
        entry = _check_entry(listed[graph.value], graph, configuration, input_size, m.where)
        gpath = _plain_file(root, entry.get("file", GRAPH_FILES[graph]), graph, m.where)
        if verify_hashes and entry["sha256"] != sha256_file(gpath):
            raise ModelError(f"{gpath}: sha256 differs from the manifest's (the file was changed after export)")
        _check_metadata(gpath, graph, m.data)
        graphs[graph] = gpath
        precisions[graph] = _precision(entry, graph, m.where)
    return ModelSpec(root, m.data, configuration, flow_source, input_size, pose_std, graphs, precisions)


def _precision(entry: dict, graph: Graph, where: Path) -> Precision:
    """A graph entry's ``precision.numerics``; fp32 without a ``precision`` field."""
    field = entry.get("precision", {"numerics": Precision.FP32.value})
    value = field.get("numerics") if isinstance(field, dict) else None
    try:
        return Precision(value)
    except ValueError:
        known = ", ".join(p.value for p in Precision)
        raise ModelError(f"{where}: graph '{graph.value}' has precision {value!r}, not one of {known}") from None
