"""The models benchmarks/fps.py measures: random-weight checkpoints in the official layouts, their export
(cached between runs), and the torch models read back from the same files.

Full size: ``MVOFormer.pth`` as the official ``Tool/Utils/load_save.py`` saves it (full configuration,
DINOv3 ViT-S+/16 inside under ``dinov3.dinov3.*``) and a released-layout Sea-RAFT state dict of the asked
variant (L = M weights run for 12 iterations). Tiny: the test suite's ``tests/support/tiny_models.py`` at 128x160.
The export runs ``mvo-export`` in a child process, so the benchmark process's peak RSS is not the
exporter's. The cache key holds the package version, the commit and a digest of the sources the graphs
are built from, so a changed exporter or model re-exports.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from mvoformer.runtime.version import package_version

from benchmarks._common import ROOT, git_commit

FULL_SIZE = (480, 640)
SOURCE_DIRS = ("export", "models", "runtime", "tests/support")  # what a graph (and its checks) is built from


class ModelsError(ValueError):
    """Checkpoints or an export that cannot be used; one line."""


@dataclass(frozen=True)
class Sources:
    """The checkpoint files a model directory was exported from (what the torch side loads)."""

    mvoformer: Path
    sea_raft: Path | None = None
    dinov3: Path | None = None
    sea_raft_variant: str | None = None

    def as_dict(self) -> dict:
        return {"mvoformer": str(self.mvoformer), "sea_raft": self.sea_raft and str(self.sea_raft),
                "dinov3": self.dinov3 and str(self.dinov3), "sea_raft_variant": self.sea_raft_variant}


@dataclass(frozen=True)
class RandomModel:
    model_dir: Path
    sources: Sources
    size: tuple[int, int]
    cached: bool  # True when an earlier run's export was reused


def source_digest() -> str:
    """sha256 over the package's Python sources that shape the graphs (paths and contents)."""
    digest = hashlib.sha256()
    for folder in SOURCE_DIRS:
        for path in sorted((ROOT / folder).rglob("*.py")):
            digest.update(str(path.relative_to(ROOT)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def default_cache_root() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "mvoformer" / "fps"


def cache_key(variant: str, tiny: bool, seed: int) -> str:
    commit = (git_commit() or "nocommit")[:12]
    return f"{package_version()}-{commit}-{source_digest()[:12]}-{'tiny' if tiny else 'full'}-{variant}-s{seed}"


def random_model(cache_root: Path, variant: str = "S", tiny: bool = False, seed: int = 0,
                 rebuild: bool = False, log=print) -> RandomModel:
    """Random checkpoints and their export under ``cache_root/<key>``, made unless a complete one is there."""
    work = Path(cache_root) / cache_key(variant, tiny, seed)
    model_dir = work / "model"
    size = _tiny_size() if tiny else FULL_SIZE
    sources = _checkpoint_paths(work, variant, tiny)
    if (model_dir / "manifest.json").is_file() and not rebuild and all(
            p is None or p.is_file() for p in (sources.mvoformer, sources.sea_raft)):
        return RandomModel(model_dir, sources, size, cached=True)
    work.mkdir(parents=True, exist_ok=True)
    log(f"writing random {'tiny' if tiny else 'full-size'} checkpoints into {work}")
    sources = _write_checkpoints(work, variant, tiny, seed)
    log(f"exporting {size[0]}x{size[1]} graphs (mvo-export in a child process)")
    export(sources, model_dir, size)
    _prune(work, log)
    return RandomModel(model_dir, sources, size, cached=False)


def _prune(work: Path, log) -> None:
    """Remove the cache entries of earlier code for the same model (~0.75 GB each at full size)."""
    kind = "-" + work.name.split("-", 3)[3]  # "-full-S-s0"
    for entry in work.parent.iterdir():
        if entry != work and entry.is_dir() and entry.name.endswith(kind):
            log(f"removing the stale export {entry}")
            shutil.rmtree(entry, ignore_errors=True)


def export(sources: Sources, out: Path, size: tuple[int, int]) -> None:
    cmd = [sys.executable, "-m", "mvoformer.cli.export", "--mvoformer", str(sources.mvoformer),
           "--out", str(out), "--height", str(size[0]), "--width", str(size[1]), "--force"]
    if sources.sea_raft is not None:
        cmd += ["--sea-raft", str(sources.sea_raft)]
    if sources.sea_raft_variant is not None:
        cmd += ["--sea-raft-variant", sources.sea_raft_variant]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["(no output)"]
        raise ModelsError(f"mvo-export failed ({done.returncode}): {tail[0]}")


def _tiny_size() -> tuple[int, int]:
    from tests.support.tiny_models import TINY_SIZE

    return tuple(TINY_SIZE)


def _checkpoint_paths(work: Path, variant: str, tiny: bool) -> Sources:
    if tiny:
        return Sources(work / "checkpoints" / "mvoformer_tiny_full.pth", work / "checkpoints" / "sea_raft_tiny.pth")
    stored = "M" if variant.upper() == "L" else variant.upper()
    return Sources(work / "MVOFormer.pth", work / f"Tartan-C-T-TSKH-kitti432x960-{stored}.pth",
                   sea_raft_variant=variant.upper())


def _write_checkpoints(work: Path, variant: str, tiny: bool, seed: int) -> Sources:
    import torch

    if tiny:
        from tests.support.tiny_models import write_tiny_checkpoints

        ck = write_tiny_checkpoints(work / "checkpoints", seed=seed)
        return Sources(ck.mvoformer, ck.sea_raft)
    from mvoformer.models.dinov3 import VITS16PLUS, random_state_dict
    from mvoformer.models.mvoformer import MVOFormerConfig, random_official_state
    from mvoformer.models.mvoformer.layout import DINOV3_PREFIX
    from mvoformer.models.sea_raft import SeaRAFTConfig, random_official_state_dict

    sources = _checkpoint_paths(work, variant, tiny)
    dino = random_state_dict(VITS16PLUS, seed=seed + 1)
    state = {**random_official_state(MVOFormerConfig.full(), seed=seed),
             **{DINOV3_PREFIX + k: v for k, v in dino.items()}}
    # The dict Tool/Utils/load_save.py saves; written under a temporary name so a crash leaves no half file.
    _save(torch, {"epoch": 0, "model_state": state}, sources.mvoformer)
    stored = "M" if variant.upper() == "L" else variant.upper()
    _save(torch, random_official_state_dict(SeaRAFTConfig.for_variant(stored), seed=seed + 2), sources.sea_raft)
    return sources


def _save(torch, obj, path: Path) -> None:
    partial = path.with_suffix(".partial")
    torch.save(obj, partial)
    partial.replace(path)


# ---- the torch side's models ---------------------------------------------------------------------------

def load_torch_models(sources: Sources):
    """``export.sources.ExportModels`` (eval, gather samplers) from the checkpoint files, as mvo-export reads them."""
    from mvoformer.export.sources import load_sources

    return load_sources(sources.mvoformer, sources.sea_raft, sources.dinov3, sources.sea_raft_variant)


def torch_parameter_counts(models) -> dict[str, int]:
    """Parameters per network (and Sea-RAFT's parts); buffers (batch-norm statistics) not counted."""
    def count(module) -> int:
        return int(sum(p.numel() for p in module.parameters()))

    counts = {"mvoformer_decoder": count(models.decoder)}
    if models.sea_raft is not None:
        raft = models.sea_raft
        counts.update({"sea_raft": count(raft), "sea_raft.fnet": count(raft.fnet), "sea_raft.cnet": count(raft.cnet),
                       "sea_raft.update_block": count(raft.update_block)})
    if models.dino is not None:
        counts["dinov3"] = count(models.dino)
    counts["total"] = sum(v for k, v in counts.items() if "." not in k)
    return counts


def onnx_initializer_counts(graphs: dict) -> dict[str, int]:
    """Elements of every graph's initializers (folded batch norms and constants included), per graph."""
    import onnx

    counts = {}
    for graph, path in graphs.items():
        model = onnx.load(str(path))
        total = 0
        for init in model.graph.initializer:
            n = 1
            for d in init.dims:
                n *= d
            total += n
        counts[getattr(graph, "value", str(graph))] = total
        del model
    return counts

