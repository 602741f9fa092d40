"""What users expect of every command: -h and --help, --version, flags shown as flags, a choice list for
every enumerated option, typer's own usage errors as one ``error:`` line like ours, a one-line message
where the torch extra is missing, and no traceback from a Ctrl-C while the interpreter shuts down."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from mvoformer.cli import eval as eval_cli
from mvoformer.cli import batch as batch_cli
from mvoformer.cli import export as export_cli
from mvoformer.cli import run as run_cli
from mvoformer.cli import train as train_cli
from mvoformer.runtime.version import package_version

from tests.support.bad_inputs import assert_error

COMMANDS = {"mvo-run": run_cli.app, "mvo-eval": eval_cli.app, "mvo-export": export_cli.app, "mvo-train": train_cli.app,
            "mvo-batch": batch_cli.app}
WIDE = {"COLUMNS": "200"}  # rich shortens long option names in narrow terminals


@pytest.mark.parametrize("name", COMMANDS)
def test_help_version_and_flags(runner, name):
    app = COMMANDS[name]
    short, long = runner.invoke(app, ["-h"], env=WIDE), runner.invoke(app, ["--help"], env=WIDE)
    assert short.exit_code == long.exit_code == 0 and short.stdout == long.stdout
    assert f"Usage: {name} [OPTIONS]" in short.stdout and "--version" in short.stdout
    assert "<bool>" not in short.stdout  # flags take no value
    version = runner.invoke(app, ["--version"])
    assert version.exit_code == 0 and version.stdout == f"mvoformer {package_version()}\n"


def test_every_enumerated_option_lists_its_choices(runner):
    texts = {name: runner.invoke(app, ["-h"], env=WIDE).stdout for name, app in COMMANDS.items()}
    for name, option, choices in [("mvo-train", "--device", "auto|cpu|cuda"),
                                  ("mvo-train", "--precision", "auto|fp32|bf16|fp16"),
                                  ("mvo-run", "--format", "tum|kitti|tartanair"), ("mvo-run", "--backend", "ba|none"),
                                  ("mvo-eval", "--align", "sim3|se3|none"), ("mvo-export", "--flow-source", "sea_raft|dis")]:
        line = next(line for line in texts[name].splitlines() if re.search(rf"{option}\b", line))
        assert choices in line, (name, line)


@pytest.mark.parametrize("name, args, fragment", [
    ("mvo-run", ["x", "--format", "xyz"], "Invalid value for '--format': 'xyz' is not one of 'tum', 'kitti', "
                                          "'tartanair'. (mvo-run -h lists the options)"),
    ("mvo-run", [], "Missing argument 'input'"),
    ("mvo-run", ["x", "--bogus"], "No such option: --bogus"),
    ("mvo-run", ["x", "--stride", "two"], "Invalid value for '--stride'"),
    ("mvo-eval", ["a.txt"], "Missing argument 'est'"),
    ("mvo-eval", ["a", "b", "--align", "sim4"], "Invalid value for '--align'"),
    ("mvo-export", ["--mvoformer", "m.pth"], "Missing option '--out'"),
    ("mvo-batch", ["a.mp4", "--out", "o", "--workers", "x"], "Invalid value for '--workers'"),
    ("mvo-train", ["--device", "gpu"], "'gpu' is not one of 'auto', 'cpu', 'cuda'"),
    ("mvo-train", ["--dry-run=3"], "Option '--dry-run' does not take a value"),
])
def test_usage_errors_are_one_line(runner, name, args, fragment):
    result = assert_error(runner.invoke(COMMANDS[name], args), fragment)
    assert len(result.stderr.strip().splitlines()) == 1 and "╭" not in result.output


BLOCK_TORCH = """
import sys
class Missing:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] == 'torch':
            raise ModuleNotFoundError(f"No module named '{name}'", name=name)
sys.meta_path.insert(0, Missing())
from mvoformer.cli.{module} import main
sys.argv = {argv!r}
main()
"""


@pytest.mark.parametrize("module, argv", [
    ("export", ["mvo-export", "--mvoformer", "MVOFormer.pth", "--sea-raft", "S.pth", "--out", "m"]),
    ("train", ["mvo-train", "--config", "default_model", "--dry-run"]),
])
def test_without_torch_one_line_names_the_extra(module, argv, tmp_path):
    code = BLOCK_TORCH.replace("{module}", module).replace("{argv!r}", repr(argv))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr == (f"error: {argv[0]} needs torch, which this install lacks: pip install 'mvoformer[torch]' "
                           "(install torch==2.13.0 first for the CPU build)\n")
    assert not (tmp_path / "m").exists()


def test_ctrl_c_after_the_command_is_ignored():
    """Once a command has ended, SIGINT is ignored: a second Ctrl-C during interpreter shutdown (which joins
    threads in threading._shutdown) would otherwise print 'Exception ignored in ...'."""
    code = """
import os, signal, threading, time
from mvoformer.cli.common import run_app
from mvoformer.cli.eval import app
import sys
sys.argv = ['mvo-eval', '--version']
def late_ctrl_c():
    time.sleep(0.5)
    os.kill(os.getpid(), signal.SIGINT)
threading.Thread(target=late_ctrl_c).start()  # a thread the interpreter waits for at exit
try:
    run_app(app)
finally:
    print(signal.getsignal(signal.SIGINT) is signal.SIG_IGN)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ, "PYTHONFAULTHANDLER": ""})
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "True" and done.stderr == ""
