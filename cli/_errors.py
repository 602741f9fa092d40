"""One-line errors for the typer commands: bad input never shows a traceback.

Our error classes (`TrajectoryFormatError`, `EvaluationError`, `DatasetError`, `InputError`, ...) are
ValueError subclasses whose messages are one line; `one_line_errors` turns them, and OS errors such
as an unwritable output path, into ``error: <message>`` on stderr and exit code 2 (the usage-error
code, as for a bad option). Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import functools
from typing import Callable, NoReturn, TypeVar

import typer

USAGE_EXIT_CODE = 2
F = TypeVar("F", bound=Callable)


def fail(message: str, code: int = USAGE_EXIT_CODE) -> NoReturn:
    """Print ``error: message`` (one line) on stderr and exit with ``code``."""
    typer.echo(f"error: {' '.join(str(message).split())}", err=True)
    raise typer.Exit(code)


def describe(error: BaseException) -> str:
    """A one-line description of an expected error."""
    if isinstance(error, OSError) and error.filename is not None and error.strerror:
        return f"{error.filename}: {error.strerror}"
    return str(error) or type(error).__name__


def one_line_errors(command: F) -> F:
    """Decorate a typer command (below ``@app.command()``) so ValueError / OSError exit 2 with one line."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except (ValueError, OSError) as error:
            fail(describe(error))

    return wrapper  # type: ignore[return-value]
