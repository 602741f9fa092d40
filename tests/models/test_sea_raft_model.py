"""The Sea-RAFT network: official numbers, the deployment path, the per-iteration path and both samplers agree."""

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
def test_final_flow_is_the_flow_of_flow_from_features_bit_for_bit(tiny):
    """The flow graph's path upsamples the flow alone; each channel is upsampled on its own, so it equals."""
    im1, im2 = frames(1, 61, 75, seed=3)
    fmap1, fmap2 = tiny.features(im1), tiny.features(im2)
    flow = tiny.final_flow(im1, im2, fmap1, fmap2)
    assert flow.shape == (1, 2, 61, 75)
    assert torch.equal(flow, tiny.flow_from_features(im1, im2, fmap1, fmap2)[0])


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


# Official outputs (princeton-vl/SEA-RAFT f41d0a7: core/raft.py RAFT with config/eval/kitti-{S,L}.json,
# test_mode, on CPU) for random_official_state_dict(seed=1) and frames(1, 125, 150, seed=6); ours agreed to
# 4.8e-6 px (S) and 1.3e-5 px (L: the M weights for 12 iterations) with either sampler.
POINTS = [(0, 0), (0, 149), (124, 0), (124, 149), (62, 75), (17, 101), (96, 33), (45, 130)]  # (y, x)
OFFICIAL = {
    "S": dict(
        flow_points=[[2.874312, -3.086384], [1.185937, -1.722628], [2.442993, -0.482085], [1.347176, -0.591494],
                     [11.374642, -6.299422], [8.501328, -6.155898], [10.604537, -4.547844], [8.541259, -4.098787]],
        flow_mean=[8.258073, -4.773778], flow_abs_mean=[8.258073, 4.773778],
        info_points=[[-0.034885, 0.058653, -0.00153, -0.071392], [-0.057008, 0.000221, -0.049357, -0.057939],
                     [-0.040594, 0.050464, 0.029667, -0.015627], [-0.032962, 0.050067, -0.004408, -0.012332]],
        info_mean=[-0.215119, 0.063463, -0.005557, -0.188646]),
    "L": dict(
        flow_points=[[-2.438246, 8.698726], [0.228597, 0.46449], [-3.433441, 1.263114], [2.282618, 4.627919],
                     [-4.62703, 22.69812], [-5.403878, 31.424746], [-14.284439, 10.032072], [1.051672, 24.1483]],
        flow_mean=[-5.187698, 17.716105], flow_abs_mean=[6.894222, 17.759853],
        info_points=[[-0.008381, 0.174534, 0.132006, 0.015166], [-0.005362, 0.133011, 0.018223, 0.106389],
                     [0.03469, 0.091263, 0.01831, 0.04099], [-0.061459, 0.072738, -0.02828, 0.011067]],
        info_mean=[-0.107207, 0.762999, 0.158622, 0.324296]),
}


def assert_official(variant, flow, info):
    """flow (1, 2, 125, 150) and info (1, 4, 125, 150) against the stored official numbers."""
    expected = {k: torch.tensor(v) for k, v in OFFICIAL[variant].items()}
    ys, xs = torch.tensor([p[0] for p in POINTS]), torch.tensor([p[1] for p in POINTS])
    tol = dict(rtol=0, atol=1e-4)  # 7x what the official code and ours differ by here: room for other CPUs
    torch.testing.assert_close(flow[0][:, ys, xs].T, expected["flow_points"], **tol)
    torch.testing.assert_close(flow[0].mean((1, 2)), expected["flow_mean"], **tol)
    torch.testing.assert_close(flow[0].abs().mean((1, 2)), expected["flow_abs_mean"], **tol)
    torch.testing.assert_close(info[0][:, ys[:4], xs[:4]].T, expected["info_points"], **tol)
    torch.testing.assert_close(info[0].mean((1, 2)), expected["info_mean"], **tol)


@torch.no_grad()
@pytest.mark.parametrize("variant", ["S", "L"])
def test_released_variants_at_small_size_match_official(variant):
    """Released widths on a non-multiple-of-8 frame: both samplers give the official numbers, unpadded."""
    config = SeaRAFTConfig.for_variant(variant)
    grid, gather = build(config, Sampler.GRID, seed=1), build(config, Sampler.GATHER, seed=1)
    im1, im2 = frames(1, 125, 150, seed=6)
    flow, info = grid(im1, im2)
    assert flow.shape == (1, 2, 125, 150) and info.shape == (1, 4, 125, 150)
    assert_official(variant, flow, info)
    flow_g, info_g = gather(im1, im2)
    torch.testing.assert_close(flow_g, flow, rtol=0, atol=1e-4)
    torch.testing.assert_close(info_g, info, rtol=0, atol=1e-4)
    assert_official(variant, flow_g, info_g)
