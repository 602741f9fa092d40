"""Bad input as one line: the error class of user input, and the ``error: ...`` / exit 2 rule of every command.

The runtime's error classes (`InputError` here, `ModelError`, `TrajectoryFormatError`, `DatasetError`,
`EvaluationError`, ...) are ValueError subclasses whose messages are one line. `one_line_errors` turns them,
and OS errors such as an unwritable output path, into ``error: <message>`` on stderr and exit code 2 (the
usage-error code, as for a bad option); anything else is a bug and keeps its traceback. No typer here: the
package's commands and the benchmarks' scripts share the rule without sharing a CLI module.
"""

from __future__ import annotations

import functools
import sys
from typing import Callable, NoReturn, TypeVar

USAGE_EXIT_CODE = 2
F = TypeVar("F", bound=Callable)


class InputError(ValueError):
    """Bad user input (intrinsics, distortion, frames, options); the message is one line."""


def describe(error: BaseException) -> str:
    """A one-line description of an expected error."""
    if isinstance(error, OSError) and error.filename is not None and error.strerror:
        return f"{error.filename}: {error.strerror}"
    return str(error) or type(error).__name__


def fail(message: str, code: int = USAGE_EXIT_CODE) -> NoReturn:
    """Print ``error: message`` (one line) on stderr and exit with ``code``."""
    sys.stderr.write(f"error: {' '.join(str(message).split())}\n")
    sys.stderr.flush()
    raise SystemExit(code)


def one_line_errors(command: F) -> F:
    """Decorate a command (below typer's ``@app.command()``) so ValueError / OSError exit 2 with one line."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except (ValueError, OSError) as error:
            fail(describe(error))

    return wrapper  # type: ignore[return-value]
