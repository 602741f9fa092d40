"""Fixtures of the command-line tests: mvo-run in-process (the CliRunner is the suite's, tests/conftest.py)."""

import pytest


@pytest.fixture
def mvo_run(runner):
    """``mvo_run(*args)``: the mvo-run command in-process on ``args`` (each one str()-ed) -> click's Result."""
    from mvoformer.cli.run import app

    return lambda *args: runner.invoke(app, [str(a) for a in args])
