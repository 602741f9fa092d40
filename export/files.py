"""Checkpoint files named on the command line: reading them once (``torch.load(weights_only=True)`` or
safetensors), their sha256 for the manifest, and the one error type of the export's inputs."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import torch

from mvoformer.models.safetensors_io import SafetensorsError, read_safetensors


class SourceError(ValueError):
    """A checkpoint (or a combination of options) that cannot be exported; one line naming the file."""


@dataclass(frozen=True)
class CheckpointFile:
    option: str  # the command-line option that named it, e.g. "--mvoformer"
    path: Path
    sha256: str

    def manifest(self) -> dict[str, str]:
        return {"file": self.path.name, "sha256": self.sha256}


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_checkpoint(path: str | Path, option: str) -> tuple[object, CheckpointFile]:
    """The object inside a ``.pth`` (``torch.load(weights_only=True)``) or ``.safetensors`` file, and its hash."""
    path = Path(path)
    if not path.is_file():
        raise SourceError(f"{option} {path}: no such file")
    if path.suffix == ".safetensors":
        try:
            obj: object = read_safetensors(path)[0]
        except SafetensorsError as error:
            raise SourceError(f"{option} {path}: not a readable checkpoint ({error})") from None
    else:
        try:
            obj = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as error:  # pickle, zip and weights_only refusals alike: all mean "not ours"
            text = str(error).strip()
            reason = text.splitlines()[0].split(". ")[0] if text else type(error).__name__
            raise SourceError(f"{option} {path}: not a readable checkpoint ({reason})") from None
    return obj, CheckpointFile(option, path, sha256_file(path))


def strip_module(state: Mapping[str, object]) -> dict[str, object]:
    if state and all(isinstance(k, str) and k.startswith("module.") for k in state):
        return {k[len("module."):]: v for k, v in state.items()}
    return dict(state)


def listing(keys: list[str], limit: int = 4) -> str:
    return ", ".join(keys[:limit]) + (f" (+{len(keys) - limit} more)" if len(keys) > limit else "")
