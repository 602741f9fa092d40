"""Every ```python block of README.md runs as written.

Each block runs in a folder of its own that holds what it names: the repository's ``benchmarks/`` (the
bundled sample clip) and, for the block that loads the official checkpoints, random-weight files in the
official layouts and under the official names (the released files cannot be downloaded here).
"""

from __future__ import annotations

import re
import runpy
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)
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
