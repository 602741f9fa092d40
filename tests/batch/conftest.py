"""Fixtures of the batch tests: the sample clip twice, a list of three sequences (one broken), mvo-batch
in-process, and mvo-run's outputs for the same clip with the same options."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.support.batch_runs import BROKEN, FRAMES, GOOD, SAMPLE


@pytest.fixture(scope="session")
def clips(tmp_path_factory) -> Path:
    """A folder with a.mp4 and b.mp4, copies of the sample clip."""
    folder = tmp_path_factory.mktemp("clips")
    for name in GOOD:
        shutil.copy(SAMPLE / "clip.mp4", folder / f"{name}.mp4")
    return folder


@pytest.fixture
def batch_list(clips, tmp_path) -> Path:
    """tmp_path/list.txt: a, broken, b with the sample's intrinsics and ground truth; tmp_path/broken.mp4 is
    the clip's first 4 kB (nothing decodes), this test's own, so that the test may repair it."""
    (tmp_path / f"{BROKEN}.mp4").write_bytes((SAMPLE / "clip.mp4").read_bytes()[:4000])
    videos = [clips / "a.mp4", tmp_path / f"{BROKEN}.mp4", clips / "b.mp4"]
    lines = [f"{v} {SAMPLE / 'intrinsics.txt'} {SAMPLE / 'groundtruth_tum.txt'}\n" for v in videos]
    (tmp_path / "list.txt").write_text("# path intrinsics gt\n" + "".join(lines))
    return tmp_path / "list.txt"


@pytest.fixture
def mvo_batch(runner):
    """``mvo_batch(*args)``: the mvo-batch command in-process -> click's Result."""
    from mvoformer.cli.batch import app

    return lambda *args: runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="session")
def mvo_run_outputs(clips, runner, tmp_path_factory) -> Path:
    """mvo-run on a.mp4 with the batch's options (same absolute paths, same thread count), its files named
    as in a batch's sequence folder (the plot's legend is the trajectory file's name)."""
    from mvoformer.cli.run import app

    out = tmp_path_factory.mktemp("mvo_run")
    args = [clips / "a.mp4", "--intrinsics", SAMPLE / "intrinsics.txt", "--gt", SAMPLE / "groundtruth_tum.txt",
            "--max-frames", FRAMES, "--threads", 1, "-o", out / "trajectory.txt", "--motions", out / "motions.txt",
            "--plot", out / "plot.png"]
    result = runner.invoke(app, [str(a) for a in args])
    assert result.exit_code == 0, result.stderr
    return out
