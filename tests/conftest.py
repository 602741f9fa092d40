"""Shared fixtures: the real recordings in ../shared/data, skipped with a reason where absent.

The repository root goes on sys.path once, here: tests import the benchmarks (``benchmarks.<module>``) and
their scaffolding (``tests.support.<module>``) from it, as ``python -m benchmarks.<name>`` does; neither
is installed with the package.
"""

import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """../shared/data beside the checkout (KITTI, EuRoC clips and evo's reference trajectories)."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real-data test: {SHARED_DATA} is absent (it exists beside the project's own checkout only)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def runner() -> CliRunner:
    """A CliRunner whose results have ``stdout`` and ``stderr`` apart (click < 8.2 mixes them by default)."""
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:  # click >= 8.2 has no mix_stderr and always keeps them apart
        return CliRunner()
