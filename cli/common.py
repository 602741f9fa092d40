"""What every command shares: its typer app (``-h``, ``--version``, flags shown as flags, typer's own usage
errors as one ``error:`` line like ours), the missing-torch message, and an exit that a late Ctrl-C
cannot turn into a traceback.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

import typer
from typer.core import TyperCommand

try:  # typer >= 0.2x ships its own copy of click
    from typer._click.exceptions import UsageError
except ImportError:  # pragma: no cover - typer on the click package
    from click.exceptions import UsageError

from mvoformer.runtime.errors import fail
from mvoformer.runtime.version import package_version

# The modules only the torch extra installs (pyproject.toml); a command that needs one names the extra.
TORCH_EXTRA_MODULES = ("torch", "onnx", "onnxscript", "safetensors")


class Command(TyperCommand):
    """A typer command whose usage errors (a bad choice, a missing argument, an unknown option) are one
    ``error: ...`` line and exit 2, as the commands' own errors are, and whose flags show no ``<bool>``."""

    def get_params(self, ctx):
        params = super().get_params(ctx)
        for param in params:
            if getattr(param, "is_flag", False):
                param.metavar = ""  # the help column shows a value's type; a flag takes none
        return params

    def make_context(self, info_name, args, parent=None, **extra):
        try:
            return super().make_context(info_name, args, parent, **extra)
        except UsageError as error:
            message = error.format_message().replace("Value error, ", "")  # typer's word for a bad choice
            fail(f"{message} ({self.name} -h lists the options)")


def command_app(help: str) -> typer.Typer:
    """The app of one command; decorate its function with ``@app.command(cls=Command, name=<its script>)`` (the
    name is the program's in messages, under a test runner as in the console script)."""
    return typer.Typer(add_completion=False, pretty_exceptions_show_locals=False, help=help,
                       context_settings={"help_option_names": ["-h", "--help"]})


def _show_version(value: bool) -> None:
    if value:
        typer.echo(f"mvoformer {package_version()}")
        raise typer.Exit()


VERSION_OPTION = typer.Option(False, "--version", callback=_show_version, is_eager=True,
                              help="Show the version and exit.")


def run_app(app: typer.Typer) -> None:
    """Run a command as its console script does. Once it has ended, Ctrl-C is ignored: a second press while
    the interpreter shuts down would otherwise print ``Exception ignored in threading._shutdown``."""
    try:
        app()
    finally:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def torch_extra(command: str) -> Iterator[None]:
    """Around the imports of a command that needs the torch extra: without it, one line saying what to install."""
    try:
        yield
    except ImportError as error:
        missing = (getattr(error, "name", None) or "").split(".")[0]
        if missing not in TORCH_EXTRA_MODULES:
            raise
        fail(f"{command} needs {missing}, which this install lacks: pip install 'mvoformer[torch]' "
             "(install torch==2.13.0 first for the CPU build)")
