"""Every code block of README.md works as written: each ```python block runs, and each mvo-* command of the
```bash blocks parses with the command's own options and choices (running them needs the official files or
minutes; the headline command on the sample runs in tests/cli/test_sample_clip.py).

Each python block runs in a folder of its own that holds what it names: the repository's ``benchmarks/`` (the
bundled sample clip) and, for the block that loads the official checkpoints, random-weight files in the
official layouts and under the official names (the released files cannot be downloaded here).
"""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest
import typer

from tests.support import readme

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = readme.blocks("python")
PROGRAMS = ("mvo-run", "mvo-eval", "mvo-export", "mvo-train")
OFFICIAL_FILES = ("MVOFormer.pth", "Tartan-C-T-TSKH-kitti432x960-S.pth")


def write_official_checkpoints(folder: Path) -> None:
    """MVOFormer.pth (full configuration, DINOv3 ViT-S+/16 inside) and Sea-RAFT S, random weights."""
    torch = pytest.importorskip("torch")
    from mvoformer.models.dinov3 import VITS16PLUS, random_state_dict
    from mvoformer.models.mvoformer import MVOFormerConfig, random_official_state
    from mvoformer.models.mvoformer.layout import DINOV3_PREFIX
    from mvoformer.models.sea_raft import SeaRAFTConfig, random_official_state_dict

    dino = {DINOV3_PREFIX + k: v for k, v in random_state_dict(VITS16PLUS, seed=1).items()}
    torch.save({"model_state": {**random_official_state(MVOFormerConfig.full(), seed=0), **dino}},
               folder / OFFICIAL_FILES[0])
    torch.save(random_official_state_dict(SeaRAFTConfig.for_variant("S"), seed=2), folder / OFFICIAL_FILES[1])


def test_readme_has_python_blocks():
    assert len(BLOCKS) >= 2


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_python_block_runs(index, tmp_path, monkeypatch, capsys):
    code = BLOCKS[index]
    (tmp_path / "benchmarks").symlink_to(ROOT / "benchmarks")
    if any(name in code for name in OFFICIAL_FILES):
        write_official_checkpoints(tmp_path)
    script = tmp_path / f"readme_block_{index}.py"
    script.write_text(code)
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(script), run_name="__main__")
    capsys.readouterr()  # what the block prints is the reader's, not the test's


def test_readme_shows_every_command():
    assert {argv[0] for argv in readme.commands()} >= set(PROGRAMS)


@pytest.mark.parametrize("argv", [a for a in readme.commands() if a[0] in PROGRAMS], ids=" ".join)
def test_readme_command_parses(argv):
    """Options, choices and argument order as the command takes them; nothing runs (no callback)."""
    import importlib

    module = importlib.import_module(f"mvoformer.cli.{argv[0].removeprefix('mvo-')}")
    command = typer.main.get_command(module.app)
    with command.make_context(argv[0], argv[1:]):
        pass
