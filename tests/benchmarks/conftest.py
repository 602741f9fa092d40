"""Shared by the replay tools' tests: one synthetic drive recorded once through the bundled default model."""

from __future__ import annotations

import pytest

from mvoformer.runtime.model_dir import load_model_dir

from benchmarks import backend_sensitivity as bs
from benchmarks._accuracy_sequences import render_synthetic


@pytest.fixture(scope="session")
def recorded():
    """(sequence, the records a back end receives over it): synthetic driving 0, 24 frames at 240x320 (long
    enough for a map to start after a start offset of 2)."""
    seq = render_synthetic(0, 24, (240, 320))
    return seq, bs.record_sequence(seq, load_model_dir(None), threads=2)
