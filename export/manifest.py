"""``manifest.json`` of a model directory, and the same facts in every graph's ``metadata_props``.

Schema: ``runtime/contract.py`` (the runtime reads it with ``runtime/model_dir.py``). Each graph carries
every manifest fact but ``graphs`` (which holds the graphs' own hashes) and ``reduction`` (measurements
made after the graphs were written, ``export/reduce.py``) as JSON-encoded strings, plus ``graph`` (its
contract name), ``inputs``, ``outputs`` and ``precision`` (its numerics), so a single file still says what
it is.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mvoformer.export.sources import ExportModels
from mvoformer.models.checkpoint_format import config_to_dict
from mvoformer.models.dinov3 import IMAGENET_MEAN, IMAGENET_STD, resize_policy
from mvoformer.runtime.contract import (MANIFEST_FORMAT, MANIFEST_NAME, MANIFEST_VERSION, MOTION_FRAME, OPSET,
                                        Graph)
from mvoformer.runtime.precision import Precision
from mvoformer.runtime.version import package_version

NOT_FACTS = ("graphs", "reduction")  # manifest entries that are not in the graphs' metadata


def token_grid(models: ExportModels, height: int, width: int) -> tuple[int, int] | None:
    """(h, w) of the DINO tokens at an H x W input, or None without a DINO graph."""
    if models.dino is None:
        return None
    patch = models.dino.backbone.config.patch_size
    rh, rw = resize_policy(height, width, models.dino.target)
    return rh // patch, rw // patch


def model_facts(models: ExportModels, height: int, width: int) -> dict[str, Any]:
    """Every manifest entry except ``graphs``."""
    dino = None
    grid = token_grid(models, height, width)
    if models.dino is not None:
        dino = {"variant": models.dino_variant, "resize": list(resize_policy(height, width, models.dino.target)),
                "mean": list(IMAGENET_MEAN), "std": list(IMAGENET_STD),
                "config": config_to_dict(models.dino.backbone.config)}
    sea_raft = None
    if models.sea_raft is not None:
        sea_raft = {"variant": models.sea_raft_variant, "iterations": models.sea_raft.config.iterations,
                    "config": config_to_dict(models.sea_raft.config)}
    return {
        "format": MANIFEST_FORMAT,
        "format_version": MANIFEST_VERSION,
        "package_version": package_version(),
        "configuration": models.configuration.value,
        "flow_source": models.flow_source.value,
        "input": {"height": height, "width": width, "channels": "RGB", "range": [0, 255]},
        "tokens": None if grid is None else {"height": grid[0], "width": grid[1], "dim": models.config.token_dim},
        "dino": dino,
        "sea_raft": sea_raft,
        "dis": None if models.dis is None else models.dis.to_manifest(),
        "pose_std": list(models.config.pose_std),
        "motion_frame": MOTION_FRAME,
        "opset": OPSET,
        "model_config": config_to_dict(models.config),
        "checkpoints": {role: None if f is None else f.manifest() for role, f in models.checkpoints.items()},
    }


def graph_entry(file: str, sha256: str, inputs: dict[str, list[int]], outputs: dict[str, list[int]],
                precision: dict[str, Any] | None = None) -> dict[str, Any]:
    """A manifest ``graphs`` entry; ``precision`` is ``{"numerics": ..., what was measured}`` (fp32 by default)."""
    return {"file": file, "sha256": sha256, "inputs": dict(inputs), "outputs": dict(outputs),
            "precision": precision or {"numerics": Precision.FP32.value}}


def metadata_props(facts: dict[str, Any], graph: Graph, inputs: dict[str, list[int]],
                   outputs: dict[str, list[int]], precision: Precision = Precision.FP32) -> dict[str, str]:
    """The graph's ``metadata_props``: strings stay strings, everything else is JSON."""
    props = {**facts, "graph": graph.value, "inputs": inputs, "outputs": outputs, "precision": precision.value}
    return {k: v if isinstance(v, str) else json.dumps(v) for k, v in props.items()}


def facts_of(manifest: dict[str, Any]) -> dict[str, Any]:
    """The manifest entries every graph's metadata carries."""
    return {k: v for k, v in manifest.items() if k not in NOT_FACTS}


def facts_from_metadata(props: dict[str, str]) -> dict[str, Any]:
    """The inverse of ``metadata_props``."""
    out: dict[str, Any] = {}
    for key, value in props.items():
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def write_manifest(directory: Path, facts: dict[str, Any], graphs: dict[str, dict[str, Any]],
                   reduction: dict[str, Any] | None = None) -> Path:
    path = Path(directory) / MANIFEST_NAME
    extra = {} if reduction is None else {"reduction": reduction}
    path.write_text(json.dumps({**facts, "graphs": graphs, **extra}, indent=2) + "\n")
    return path
