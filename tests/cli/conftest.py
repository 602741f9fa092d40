"""Fixtures of the command-line tests: mvo-run in-process (the CliRunner is the suite's, tests/conftest.py), the tiny
model it runs, and frames to run it on."""

import pytest

from tests.support.bad_inputs import image_folder


@pytest.fixture
def mvo_run(runner):
    """``mvo_run(*args)``: the mvo-run command in-process on ``args`` (each one str()-ed) -> click's Result."""
    from mvoformer.cli.run import app

    return lambda *args: runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """A tiny flow-only DIS model directory, exported by mvo-export (once per process, copied per module)."""
    pytest.importorskip("torch")
    from tests.support.tiny_models import tiny_model_dir

    return tiny_model_dir(tmp_path_factory.mktemp("model"), "flow_only", "dis")


@pytest.fixture
def frames(tmp_path):
    """Six textured 160x120 frames named 000000.png, ... (intrinsics: 100,100,80,60)."""
    return image_folder(tmp_path / "frames")


@pytest.fixture
def fake_model(tmp_path):
    """A folder that is no model: errors found before the model is read must not need one."""
    (tmp_path / "no_model").mkdir()
    return tmp_path / "no_model"
