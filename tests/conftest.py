"""Shared fixtures: the real recordings in ../shared/data, skipped with a reason where absent."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """../shared/data beside the checkout (KITTI, EuRoC clips and evo's reference trajectories)."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real-data test: {SHARED_DATA} is absent (it exists beside the project's own checkout only)")
    return SHARED_DATA
