"""The Sea-RAFT network: the deployment path, the per-iteration path and both samplers agree."""

import dataclasses

import pytest
import torch

from mvoformer.models.sea_raft import Sampler, SeaRAFT, SeaRAFTConfig, random_official_state_dict, remap_sea_raft

TINY = SeaRAFTConfig(trunk_blocks=(2, 1, 2), initial_dim=8, block_dims=(12, 16, 20), dim=8, radius=2,
                     corr_levels=2, iterations=3, num_blocks=1)


def build(config, sampler=Sampler.GRID, seed=0):
    model = SeaRAFT(config, sampler=sampler)
    model.load_state_dict(remap_sea_raft(random_official_state_dict(config, seed=seed), config))
    return model.eval()


def frames(b, h, w, seed=0):
    """Two frames in [0, 255]: a smooth random texture and the same shifted by (3, 2) pixels plus noise."""
    g = torch.Generator().manual_seed(seed)
    base = torch.nn.functional.interpolate(torch.rand(b, 3, h // 4 + 2, w // 4 + 2, generator=g), size=(h + 8, w + 8),
                                           mode="bilinear", align_corners=False) * 255
    return base[:, :, 4:4 + h, 4:4 + w].contiguous(), base[:, :, 2:2 + h, 1:1 + w] + torch.rand(b, 3, h, w, generator=g)


@pytest.fixture(scope="module")
def tiny():
    return build(TINY)


@torch.no_grad()
def test_forward_is_features_then_flow_from_features(tiny):
    im1, im2 = frames(2, 61, 75)
    flow, info = tiny(im1, im2)
    assert flow.shape == (2, 2, 61, 75) and info.shape == (2, 4, 61, 75)
    fmap1, fmap2 = tiny.features(im1), tiny.features(im2)
    assert fmap1.shape == (2, 2 * TINY.dim, 8, 10)  # of the 64x80 padded frame
    flow2, info2 = tiny.flow_from_features(im1, im2, fmap1, fmap2)
    assert torch.equal(flow, flow2) and torch.equal(info, info2)
    assert flow.abs().max() > 0.1 and torch.isfinite(flow).all() and torch.isfinite(info).all()


@torch.no_grad()
def test_all_iterations_ends_at_forward(tiny):
    im1, im2 = frames(1, 64, 72, seed=1)
    flows, infos = tiny.forward_all_iterations(im1, im2)
    assert len(flows) == len(infos) == TINY.iterations + 1
    flow, info = tiny(im1, im2)
    torch.testing.assert_close(flows[-1], flow, rtol=0, atol=1e-5)
    torch.testing.assert_close(infos[-1], info, rtol=0, atol=1e-5)
    assert (flows[0] - flows[-1]).abs().max() > 1e-3  # the iterations do change the estimate


@torch.no_grad()
def test_zero_iterations_is_the_initial_estimate():
    config = dataclasses.replace(TINY, iterations=0)
    model = build(config)
    im1, im2 = frames(1, 64, 64, seed=2)
    flows, infos = model.forward_all_iterations(im1, im2)
    flow, info = model(im1, im2)
    assert len(flows) == 1 and torch.equal(flows[0], flow) and torch.equal(infos[0], info)


@torch.no_grad()
def test_gather_sampler_gives_the_grid_numbers(tiny):
    gather = build(TINY, sampler=Sampler.GATHER)
    im1, im2 = frames(2, 61, 75, seed=3)
    flow, info = tiny(im1, im2)
    flow_g, info_g = gather(im1, im2)
    torch.testing.assert_close(flow_g, flow, rtol=0, atol=1e-4)
    torch.testing.assert_close(info_g, info, rtol=0, atol=1e-4)


@torch.no_grad()
def test_batch_items_are_independent(tiny):
    im1, im2 = frames(2, 64, 64, seed=4)
    flow, info = tiny(im1, im2)
    flow1, info1 = tiny(im1[1:], im2[1:])
    torch.testing.assert_close(flow[1:], flow1, rtol=0, atol=1e-5)
    torch.testing.assert_close(info[1:], info1, rtol=0, atol=1e-5)


def test_bad_inputs_are_named(tiny):
    im1, im2 = frames(1, 64, 64)
    with pytest.raises(ValueError, match="too small"):
        tiny(im1[..., :24, :], im2[..., :24, :])  # 1/8 map of 3 rows: 1 row at level 1
    with pytest.raises(ValueError, match=r"\(B, 3, H, W\)"):
        tiny.features(im1[:, :2])
    with pytest.raises(ValueError, match="differ in shape"):
        tiny(im1, im2[..., :56])
    fmap = tiny.features(im1)
    with pytest.raises(ValueError, match="fmap2"):
        tiny.flow_from_features(im1, im2, fmap, fmap[:, :, :4])


def test_gradients_reach_every_part(tiny):
    model = build(TINY).train()
    im1, im2 = frames(2, 64, 64, seed=5)
    flows, infos = model.forward_all_iterations(im1, im2)
    sum(f.abs().mean() + i.abs().mean() for f, i in zip(flows, infos)).backward()
    for name in ("fnet.conv1.weight", "cnet.conv1.weight", "update_block.encoder.convc1.weight",
                 "update_block.refine.0.gamma", "upsample_weight.2.weight", "flow_head.2.weight"):
        grad = dict(model.named_parameters())[name].grad
        assert grad is not None and grad.abs().sum() > 0, name


@torch.no_grad()
def test_released_s_at_small_size_both_samplers():
    """The released S widths on a non-multiple-of-8 frame: both samplers agree, shapes are unpadded."""
    config = SeaRAFTConfig.for_variant("S")
    grid, gather = build(config, Sampler.GRID, seed=1), build(config, Sampler.GATHER, seed=1)
    im1, im2 = frames(1, 125, 150, seed=6)
    flow, info = grid(im1, im2)
    assert flow.shape == (1, 2, 125, 150) and info.shape == (1, 4, 125, 150)
    flow_g, info_g = gather(im1, im2)
    torch.testing.assert_close(flow_g, flow, rtol=0, atol=1e-4)
    torch.testing.assert_close(info_g, info, rtol=0, atol=1e-4)
