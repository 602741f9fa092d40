"""Checkpoint files named on the command line: reading them once (``torch.load(weights_only=True)`` or
safetensors), their sha256 for the manifest, and the one error type of the export's inputs."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mvoformer.models.weights_file import WeightsFileError, load_weights_file, sha256_file


class SourceError(ValueError):
    """A checkpoint (or a combination of options) that cannot be exported; one line naming the file."""


@dataclass(frozen=True)
class CheckpointFile:
    option: str  # the command-line option that named it, e.g. "--mvoformer"
    path: Path
    sha256: str

    def manifest(self) -> dict[str, str]:
        return {"file": self.path.name, "sha256": self.sha256}


def read_checkpoint(path: str | Path, option: str) -> tuple[object, CheckpointFile]:
    """The object inside a ``.pth`` (``torch.load(weights_only=True)``) or ``.safetensors`` file, and its hash."""
    path = Path(path)
    try:
        obj = load_weights_file(path)
    except WeightsFileError as error:
        raise SourceError(f"{option} {path}: {error.reason}") from None
    return obj, CheckpointFile(option, path, sha256_file(path))
