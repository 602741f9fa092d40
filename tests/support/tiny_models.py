"""Tiny random-weight checkpoints and model directories: test scaffolding (also the fps benchmark's --tiny run).

>>> model_dir = tiny_model_dir(tmp_path, Configuration.FULL, FlowSource.SEA_RAFT)   # a real mvo-export output
>>> models = tiny_models(Configuration.FULL, FlowSource.SEA_RAFT)   # the torch models it was exported from

Reduced widths, official key layouts (so every loader path runs), 128 x 160 input. The first call per
(configuration, flow source, seed, size) exports (tens of seconds); later calls in the same process copy
that export (milliseconds), so many tests can each take their own directory. ``model_dir_parity``
compares every graph of an exported directory with torch, as the exporter's verification does.
"""

from __future__ import annotations

import atexit
import contextlib
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from mvoformer.models.checkpoint_format import config_to_dict, training_checkpoint
from mvoformer.export.parity import Parity
from mvoformer.models.dinov3 import VITS16PLUS, random_state_dict
from mvoformer.models.mvoformer import MVOFormerConfig, load_mvoformer_state, random_official_state
from mvoformer.models.mvoformer.layout import DINOV3_PREFIX
from mvoformer.models.sea_raft import SeaRAFTConfig, random_official_state_dict
from mvoformer.runtime.contract import Configuration, FlowSource, Graph
from mvoformer.runtime.dis_flow import DISParams

if TYPE_CHECKING:
    from mvoformer.export.registry import Examples
    from mvoformer.export.sources import ExportModels

TINY_SIZE = (128, 160)  # (height, width): the smallest the 4-level Sea-RAFT pyramid allows, in multiples of 8
TINY_SEA_RAFT = SeaRAFTConfig(trunk_blocks=(1, 1, 1), initial_dim=8, block_dims=(8, 12, 16), dim=16,
                              iterations=2, num_blocks=1)
TINY_DINO = replace(VITS16PLUS, name="vits16plus-tiny", embed_dim=16, depth=2, num_heads=2)


def tiny_mvoformer_config(configuration: Configuration | str) -> MVOFormerConfig:
    return MVOFormerConfig.tiny(semantic=Configuration(configuration) is Configuration.FULL)


@dataclass(frozen=True)
class TinyCheckpoints:
    mvoformer: Path
    sea_raft: Path | None
    dinov3: Path | None  # a separate DINOv3 file (only with dino_inside=False)


def write_tiny_checkpoints(directory: str | Path, configuration: Configuration | str = Configuration.FULL,
                           flow_source: FlowSource | str = FlowSource.SEA_RAFT, seed: int = 0,
                           dino_inside: bool = True, own_names: bool = False) -> TinyCheckpoints:
    """Tiny random checkpoints in the formats ``mvo-export`` reads (see ``models.checkpoint_format``).

    The MVOFormer file is a training checkpoint: config entry, official-layout ``model_state`` (or
    PoseNetwork names with ``own_names``), the DINOv3 weights inside it (``dinov3.dinov3.*``) or, with
    ``dino_inside=False``, in a separate file. A DIS model says so in its ``flow_source`` / ``dis`` entries.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    configuration, flow_source = Configuration(configuration), FlowSource(flow_source)
    config = tiny_mvoformer_config(configuration)
    full = configuration is Configuration.FULL
    state = random_official_state(config, seed=seed, semantic_block=full)
    if own_names:
        state = dict(load_mvoformer_state(state, configuration, base_config=config).network_state)
    extra: dict = {"flow_source": flow_source.value, "epoch": 3}
    if flow_source is FlowSource.DIS:
        extra["dis"] = DISParams().to_manifest()
    dinov3 = None
    if full:
        dino_state = random_state_dict(TINY_DINO, seed=seed + 1)
        extra["dinov3_config"] = TINY_DINO
        if not dino_inside:
            dinov3 = directory / "dinov3_tiny.pth"
            torch.save(dino_state, dinov3)
        elif own_names:
            extra["dinov3_state"] = dino_state
        else:
            state.update({DINOV3_PREFIX + k: v for k, v in dino_state.items()})
    mvoformer = directory / f"mvoformer_tiny_{configuration.value}.pth"
    torch.save(training_checkpoint(state, config, **extra), mvoformer)
    sea_raft = None
    if flow_source is FlowSource.SEA_RAFT:
        sea_raft = directory / "sea_raft_tiny.pth"
        torch.save({"config": config_to_dict(TINY_SEA_RAFT),
                    "state_dict": random_official_state_dict(TINY_SEA_RAFT, seed=seed + 2)}, sea_raft)
    return TinyCheckpoints(mvoformer, sea_raft, dinov3)


@contextlib.contextmanager
def one_torch_thread() -> Iterator[None]:
    """Run torch on one thread. Tiny models are thousands of microsecond ops; with two threads on cores
    that other processes share, every op waits at an OpenMP barrier for a descheduled thread, which made
    a 0.1 s pipeline take 3 to 9 s. One thread is as fast unloaded and steady loaded."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


_CACHE: dict[tuple, tuple[object, Path]] = {}
_CACHE_ROOT: Path | None = None


def _cache_root() -> Path:
    global _CACHE_ROOT
    if _CACHE_ROOT is None:
        _CACHE_ROOT = Path(tempfile.mkdtemp(prefix="mvoformer-tiny-models-"))
        atexit.register(shutil.rmtree, _CACHE_ROOT, True)
    return _CACHE_ROOT


def _tiny_export(configuration: Configuration, flow_source: FlowSource, seed: int, size: tuple[int, int]):
    """(ExportModels, exported model directory), made once per process and key."""
    key = (configuration, flow_source, seed, tuple(size))
    if key not in _CACHE:
        with one_torch_thread():
            _CACHE[key] = _export(configuration, flow_source, seed, size)
    return _CACHE[key]


def _export(configuration: Configuration, flow_source: FlowSource, seed: int, size: tuple[int, int]):
    from mvoformer.export.exporter import export_model_dir
    from mvoformer.export.sources import load_sources

    work = _cache_root() / f"{configuration.value}-{flow_source.value}-{seed}-{size[0]}x{size[1]}"
    ck = write_tiny_checkpoints(work / "checkpoints", configuration, flow_source, seed)
    models = load_sources(ck.mvoformer, ck.sea_raft, flow_source=flow_source)
    export_model_dir(models, work / "model", height=size[0], width=size[1])
    return models, work / "model"


def tiny_models(configuration: Configuration | str = Configuration.FULL,
                flow_source: FlowSource | str = FlowSource.SEA_RAFT, seed: int = 0, size: tuple[int, int] = TINY_SIZE):
    """The torch models (``sources.ExportModels``) that ``tiny_model_dir`` exports, loaded from the tiny files."""
    return _tiny_export(Configuration(configuration), FlowSource(flow_source), seed, size)[0]


def model_dir_parity(models: ExportModels, directory: str | Path, examples: Examples,
                     threads: int | None = None) -> dict[tuple[Graph, str], Parity]:
    """ORT CPU vs torch eager for every graph of an exported ``directory`` (exported from ``models``) on
    ``examples`` (``registry.make_examples``): {(Graph, output name): Parity}, in the contract's order."""
    from mvoformer.export.exporter import graph_parity
    from mvoformer.export.registry import graph_specs

    out = {}
    for spec in graph_specs(models.configuration, models.flow_source):
        names_in, names_out = spec.input_names(models.configuration), spec.output_names(models.configuration)
        result = graph_parity(Path(directory) / spec.file, spec.build(models), spec.inputs(examples), names_in,
                              names_out, threads)
        out.update({(spec.graph, name): p for name, p in result.items()})
    return out


def tiny_model_dir(tmp_path: str | Path, configuration: Configuration | str = Configuration.FULL,
                   flow_source: FlowSource | str = FlowSource.SEA_RAFT, seed: int = 0,
                   size: tuple[int, int] = TINY_SIZE) -> Path:
    """A model directory exported from tiny random checkpoints, copied into ``tmp_path``; returns its path."""
    configuration, flow_source = Configuration(configuration), FlowSource(flow_source)
    source = _tiny_export(configuration, flow_source, seed, size)[1]
    target = Path(tmp_path) / f"model-{configuration.value}-{flow_source.value}-{seed}"
    shutil.copytree(source, target)
    return target
