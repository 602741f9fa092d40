"""Fixtures of the command-line tests: one way to run a typer app in-process, stderr kept apart."""

import pytest
from typer.testing import CliRunner


@pytest.fixture(scope="session")
def runner() -> CliRunner:
    """A CliRunner whose results have ``stdout`` and ``stderr`` apart (click < 8.2 mixes them by default)."""
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:  # click >= 8.2 has no mix_stderr and always keeps them apart
        return CliRunner()


@pytest.fixture
def mvo_run(runner):
    """``mvo_run(*args)``: the mvo-run command in-process on ``args`` (each one str()-ed) -> click's Result."""
    from mvoformer.cli.run import app

    return lambda *args: runner.invoke(app, [str(a) for a in args])
