"""The exported graphs chained by the runtime (Odometry) give TorchPipeline's motions, in both of its modes."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mvoformer.export.parity import parity
from mvoformer.export.registry import PIPELINE_MOTION_TOLERANCE, example_intrinsics, textured_frames
from mvoformer.models.pipeline import TorchPipeline
from mvoformer.runtime.contract import FlowSource
from mvoformer.runtime.dis_flow import DISFlow, DISParams, grey_u8
from mvoformer.runtime.odometry import Odometry
from mvoformer.runtime.preprocess import intrinsics_layer

from tests.support.tiny_models import TINY_SIZE

FRAMES = 4


def bgr_frames(count: int, height: int, width: int) -> list[np.ndarray]:
    """uint8 BGR frames as cv2 decodes them; the texture moves (+3, +2) px per frame."""
    rgb = textured_frames(count, height, width, seed=5)  # (N, 3, H, W), integer valued
    return [np.ascontiguousarray(f.permute(1, 2, 0).numpy()[:, :, ::-1].astype(np.uint8)) for f in rgb]


def runtime_motions(directory, frames, intrinsics) -> tuple[np.ndarray, list[np.ndarray]]:
    vo = Odometry(directory, intrinsics=intrinsics.as_tuple(), device="cpu", threads=2,
                  backend="none")
    poses = [pose for frame in frames for pose in vo.track(frame)]
    images = [vo.preprocess(frame) for frame in frames]  # exactly what the graphs were fed
    assert poses[0].motion is None
    return np.stack([p.motion for p in poses[1:]]), images


@pytest.mark.parametrize("official_style", [False, True], ids=["chained", "official"])
def test_runtime_chain_equals_torch_pipeline(tiny, official_style):
    models, directory = tiny
    h, w = TINY_SIZE
    intrinsics = example_intrinsics(h, w)
    frames = bgr_frames(FRAMES, h, w)
    got, images = runtime_motions(directory, frames, intrinsics)
    flows = None
    if models.flow_source is FlowSource.DIS:  # the runtime's own DIS on the same grey images
        dis = DISFlow(DISParams.from_manifest(models.dis.to_manifest()))
        flows = [torch.from_numpy(dis(grey_u8(a), grey_u8(b))) for a, b in zip(images, images[1:])]
    pipeline = TorchPipeline(models.decoder, models.sea_raft, models.dino, official_style=official_style)
    layer = torch.from_numpy(intrinsics_layer(h, w, intrinsics)[None])
    expected = pipeline.motions([torch.from_numpy(i) for i in images], layer, flows).numpy()
    p = parity(got, expected)
    print(f"{models.configuration.value}/{models.flow_source.value} {'official' if official_style else 'chained'}: "
          f"{p.describe()}")
    assert got.shape == (FRAMES - 1, 6)
    assert p.scale > 1e-3  # random weights still give motions worth comparing
    assert p.within(PIPELINE_MOTION_TOLERANCE), p.describe()


def test_official_style_equals_chained(tiny_full):
    """Per-frame caching, one final upsampling and gather samplers change nothing but float rounding."""
    models, _ = tiny_full
    h, w = TINY_SIZE
    images = list(textured_frames(FRAMES, h, w, seed=5).split(1))
    layer = torch.from_numpy(intrinsics_layer(h, w, example_intrinsics(h, w))[None])
    chained = TorchPipeline(models.decoder, models.sea_raft, models.dino).motions(images, layer)
    official = TorchPipeline(models.decoder, models.sea_raft, models.dino, official_style=True).motions(images, layer)
    assert parity(chained.numpy(), official.numpy()).rel < 1e-5


def test_pipeline_refuses_a_missing_flow(tiny_dis):
    models, _ = tiny_dis
    pipeline = TorchPipeline(models.decoder, None, models.dino)
    h, w = TINY_SIZE
    with pytest.raises(ValueError, match="flows are needed"):
        pipeline.motions(list(textured_frames(2, h, w).split(1)), torch.zeros(1, 2, h, w))
