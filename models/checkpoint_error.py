"""The errors of every weights loader, as one hierarchy: each is a ``CheckpointError`` with a one-line message.

``CheckpointError`` is what the Sea-RAFT, DINOv3 and MVOFormer loaders raise (each package re-exports it
under that name). The subclasses exist where a caller must tell the case apart: ``WeightsFileError`` (the
file itself cannot be read; ``reason`` without the path, so a loader can name the file its own way),
``TrainingCheckpointError`` (not a training checkpoint of this project: ``init_from`` then tries the
official layout) and ``ConfigError`` (a checkpoint's configuration entry that does not fit its dataclass).
All are ValueErrors, so the CLIs print the message as one line and exit 2.
"""

from __future__ import annotations

from pathlib import Path


class CheckpointError(ValueError):
    """A weights file or state dict that cannot be loaded; the one-line message names the file or keys at fault."""


class WeightsFileError(CheckpointError):
    """A file that is absent or not readable as weights at all; ``str()`` is ``"{path}: {reason}"``."""

    def __init__(self, path: Path, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path, self.reason = path, reason


class TrainingCheckpointError(CheckpointError):
    """A file that is not a readable training checkpoint of this project; the message names it."""


class ConfigError(CheckpointError):
    """A configuration dict that does not fit its dataclass; the one-line message names the fields."""
