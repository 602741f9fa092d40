"""Tiny datasets in the official layout, written per test into tmp_path."""

from __future__ import annotations

import pytest
import torch

from mvoformer.models.training.toy import write_toy_dataset


@pytest.fixture
def toy(tmp_path):
    """A 2-sequence, 6-frame, 48 x 64 dataset root (10 pairs)."""
    return write_toy_dataset(tmp_path / "toy", sequences=2, frames=6, size=(48, 64))


@pytest.fixture(autouse=True)
def restore_torch_globals():
    """Training sets torch's thread count and deterministic mode process-wide: give them back."""
    threads = torch.get_num_threads()
    deterministic = torch.are_deterministic_algorithms_enabled()
    warn_only = torch.is_deterministic_algorithms_warn_only_enabled()
    yield
    torch.set_num_threads(threads)
    if (torch.are_deterministic_algorithms_enabled(), torch.is_deterministic_algorithms_warn_only_enabled()) != (
            deterministic, warn_only):
        torch.use_deterministic_algorithms(deterministic, warn_only=warn_only)
