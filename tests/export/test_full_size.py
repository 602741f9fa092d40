"""Full size: official-layout random checkpoints (MVOFormer.pth with ViT-S+/16 inside, Sea-RAFT S) through
mvo-export at 480x640; each graph against torch, and the runtime's chain against TorchPipeline.

About 4 minutes on a 2-core CPU (export ~2 min, torch eager Sea-RAFT ~10 s per pair): marked slow.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mvoformer.export.parity import parity
from mvoformer.export.registry import (PIPELINE_MOTION_TOLERANCE, TOLERANCES, example_intrinsics, make_examples,
                                       textured_frames)
from mvoformer.export.sources import load_sources
from mvoformer.models.dinov3 import VITS16PLUS, random_state_dict
from mvoformer.models.mvoformer import MVOFormerConfig, random_official_state
from mvoformer.models.mvoformer.layout import DINOV3_PREFIX
from mvoformer.models.pipeline import TorchPipeline
from mvoformer.models.sea_raft import SeaRAFTConfig, random_official_state_dict
from mvoformer.runtime.contract import Configuration, FlowSource
from mvoformer.runtime.model_dir import load_model_dir
from mvoformer.runtime.odometry import Odometry
from mvoformer.runtime.preprocess import intrinsics_layer

from tests.support.tiny_models import model_dir_parity

pytestmark = pytest.mark.slow


@pytest.fixture(autouse=True)
def torch_threads():
    """Full-size tensors: torch keeps its default threads (overrides the conftest's one-thread fixture)."""
    yield

H, W = 480, 640


@pytest.fixture(scope="module")
def official_files(tmp_path_factory):
    """MVOFormer.pth as Tool/Utils/load_save.py saves it (1015 keys) and a released-layout Sea-RAFT S."""
    root = tmp_path_factory.mktemp("official")
    dino = random_state_dict(VITS16PLUS, seed=1)
    state = random_official_state(MVOFormerConfig.full(), seed=0)
    full = {**state, **{DINOV3_PREFIX + k: v for k, v in dino.items()}}
    assert len(full) == 1015
    torch.save({"epoch": 30, "model_state": full, "optimizer_state": {}, "best_result": 0.1, "best_epoch": 29,
                "test_loss": 0.2, "scaler_state": {}}, root / "MVOFormer.pth")
    torch.save(random_official_state_dict(SeaRAFTConfig.for_variant("S"), seed=2),
               root / "Tartan-C-T-TSKH-kitti432x960-S.pth")
    torch.save({"model_state": state}, root / "MVOFormer_nodino.pth")
    torch.save(dino, root / "dinov3_vits16plus_pretrain_lvd1689m-4057cbaa.pth")
    return root


@pytest.fixture(scope="module")
def exported(official_files, tmp_path_factory):
    from typer.testing import CliRunner

    from mvoformer.cli.export import app

    out = tmp_path_factory.mktemp("export") / "model"
    result = CliRunner().invoke(app, ["--mvoformer", str(official_files / "MVOFormer.pth"), "--sea-raft",
                                      str(official_files / "Tartan-C-T-TSKH-kitti432x960-S.pth"), "--out", str(out)])
    assert result.exit_code == 0, result.output + repr(result.exception)
    print(result.output)
    models = load_sources(official_files / "MVOFormer.pth", official_files / "Tartan-C-T-TSKH-kitti432x960-S.pth")
    return models, out


def test_full_size_graphs_match_torch(exported):
    models, out = exported
    spec = load_model_dir(out)
    assert spec.configuration is Configuration.FULL and spec.input_size == (H, W)
    assert spec.manifest["tokens"] == {"height": 24, "width": 32, "dim": 384}
    assert spec.manifest["sea_raft"]["variant"] == "S" and spec.manifest["sea_raft"]["iterations"] == 4
    assert spec.manifest["dino"]["variant"] == "vits16plus" and spec.manifest["dino"]["resize"] == [384, 512]
    results = model_dir_parity(models, out, make_examples(models, H, W, seed=11))
    assert {graph for graph, _ in results} == set(spec.graphs)  # every graph of the directory
    for (graph, name), p in results.items():
        print(f"{graph.value}.{name}: {p.describe()}")
        assert p.within(TOLERANCES[(graph, name)]), f"{graph.value}.{name}: {p.describe()}"


def test_full_size_chain_equals_torch_pipeline(exported):
    models, out = exported
    k = example_intrinsics(H, W)
    rgb = textured_frames(3, H, W, seed=5)  # two pairs: torch eager with gather sampling takes ~10 s per flow
    vo = Odometry(out, intrinsics=k.as_tuple(), device="cpu", threads=2, bgr=False, backend="none")
    got = np.stack([vo.track(f.permute(1, 2, 0).numpy().astype(np.uint8))[0].motion for f in rgb][1:])
    layer = torch.from_numpy(intrinsics_layer(H, W, k)[None])
    for official_style in (False, True):
        expected = TorchPipeline(models.decoder, models.sea_raft, models.dino, official_style).motions(rgb, layer)
        p = parity(got, expected.numpy())
        print(f"chain vs TorchPipeline(official_style={official_style}): {p.describe()}")
        assert p.within(PIPELINE_MOTION_TOLERANCE), p.describe()


def test_full_size_dinov3_from_a_separate_file(official_files):
    """MVOFormer.pth without its DINOv3 part + Meta's ViT-S+/16 file = the same models."""
    separate = load_sources(official_files / "MVOFormer_nodino.pth", dinov3=official_files /
                            "dinov3_vits16plus_pretrain_lvd1689m-4057cbaa.pth", flow_source=FlowSource.DIS)
    inside = load_sources(official_files / "MVOFormer.pth", flow_source=FlowSource.DIS)
    assert separate.dino_variant == inside.dino_variant == "vits16plus"
    a, b = separate.dino.state_dict(), inside.dino.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[key], b[key]) for key in a)
    assert separate.checkpoints["dinov3"].path.name.startswith("dinov3_vits16plus")
