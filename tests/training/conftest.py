"""Tiny datasets in the official layout, written per test into tmp_path."""

from __future__ import annotations

import pytest

from mvoformer.models.training.reproducibility import torch_globals_kept
from tests.support.toy_dataset import write_toy_dataset


@pytest.fixture
def toy(tmp_path):
    """A 2-sequence, 6-frame, 48 x 64 dataset root (10 pairs)."""
    return write_toy_dataset(tmp_path / "toy", sequences=2, frames=6, size=(48, 64))


@pytest.fixture(autouse=True)
def restore_torch_globals():
    """Training sets torch's thread count and deterministic mode process-wide: give them back."""
    with torch_globals_kept():
        yield
