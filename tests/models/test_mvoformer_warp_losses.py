"""Token warp (analytic shifts) and the training loss (zero at the target, analytic uncertainty term)."""

import math

import pytest
import torch

from mvoformer.models.mvoformer.losses import LossWeights, motion_targets, mvoformer_loss, uncertainty_loss
from mvoformer.models.mvoformer.warp import resize_flow, token_similarity, warp_tokens
from mvoformer.models.sampling import Sampler

H, W = 6, 8  # token grid


def prev_tokens(seed=0):
    return torch.randn(2, 5, H, W, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)


def constant_flow(dx, dy, scale=1):
    """A constant flow at `scale` x the token resolution, in pixels of that resolution."""
    flow = torch.empty(2, 2, H * scale, W * scale, dtype=torch.float64)
    flow[:, 0], flow[:, 1] = dx * scale, dy * scale
    return flow


@pytest.mark.parametrize("sampler", [Sampler.GRID, Sampler.GATHER])
@pytest.mark.parametrize("scale", [1, 16])
def test_positive_half_pixel_shift(sampler, scale):
    """Token (x, y) reads prev(x - 1.5, y - 0.5): the mean of four neighbours; left and top borders invalid."""
    prev = prev_tokens()
    warped, valid = warp_tokens(prev, constant_flow(1.5, 0.5, scale), sampler)
    expected_valid = torch.zeros(2, 1, H, W, dtype=torch.float64)
    expected_valid[..., 1:, 2:] = 1  # x - 1.5 >= 0 from x = 2, y - 0.5 >= 0 from y = 1
    torch.testing.assert_close(valid, expected_valid, atol=0, rtol=0)
    mean4 = 0.25 * (prev[..., :-1, :-2] + prev[..., :-1, 1:-1] + prev[..., 1:, :-2] + prev[..., 1:, 1:-1])
    torch.testing.assert_close(warped[..., 1:, 2:], mean4, atol=1e-9, rtol=0)
    assert warped[..., :1, :].abs().max() == 0 and warped[..., :, :2].abs().max() == 0


@pytest.mark.parametrize("sampler", [Sampler.GRID, Sampler.GATHER])
def test_negative_integer_shift_and_right_border(sampler):
    """Token reads prev(x + 2, y + 1): an exact copy; x + 2 beyond the last column is invalid."""
    prev = prev_tokens(1)
    warped, valid = warp_tokens(prev, constant_flow(-2.0, -1.0), sampler)
    torch.testing.assert_close(warped[..., :-1, :-2], prev[..., 1:, 2:], atol=1e-12, rtol=0)
    assert valid[..., :-1, :-2].min() == 1 and valid[..., -1:, :].max() == 0 and valid[..., :, -2:].max() == 0


def test_half_covered_border_token_is_invalid():
    """Inside [0, w) but only half its bilinear weight on the map (ones-map 0.5, not > 0.5): invalid."""
    _, valid = warp_tokens(prev_tokens(), constant_flow(-1.5, 0.0))
    assert valid[..., W - 3].min() == 1 and valid[..., W - 2].max() == 0  # sources w - 1.5 and w - 0.5


def test_resize_flow_scales_values():
    flow = torch.stack([torch.full((1, 48, 64), 16.0), torch.full((1, 48, 64), -8.0)], dim=1)
    small = resize_flow(flow, 6, 8)
    torch.testing.assert_close(small, torch.stack([torch.full((1, 6, 8), 2.0), torch.full((1, 6, 8), -1.0)], 1))


def test_similarity_is_one_where_tokens_follow_the_flow():
    prev = prev_tokens(2)
    flow = constant_flow(-2.0, -1.0)
    cur, _ = warp_tokens(prev, flow)
    cos, valid = token_similarity(cur, prev, flow)
    assert cos.shape == (2, H, W) and not cos.requires_grad
    torch.testing.assert_close(cos[valid[:, 0] > 0], torch.ones(int(valid.sum()), dtype=torch.float64))


def test_samplers_agree_on_random_flow():
    prev = prev_tokens(3).float()
    g = torch.Generator().manual_seed(4)
    flow = torch.randn(2, 2, 96, 128, generator=g) * 30
    cur = torch.randn(2, 5, H, W, generator=g)
    a = token_similarity(cur, prev, flow, Sampler.GRID)
    b = token_similarity(cur, prev, flow, Sampler.GATHER)
    torch.testing.assert_close(a[0], b[0], atol=1e-6, rtol=0)
    torch.testing.assert_close(a[1], b[1], atol=0, rtol=0)


def test_motion_targets():
    motion = torch.tensor([[0.3, -0.4, 0.0, 0.013, 0.026, -0.0065]])
    torch.testing.assert_close(motion_targets(motion), torch.tensor([[0.6, -0.8, 0.0, 1.0, 2.0, -0.5]]))


def targets_and_predictions(layers=3, b=4):
    g = torch.Generator().manual_seed(0)
    target = motion_targets(torch.randn(b, 6, generator=g) * 0.05)
    scale = torch.rand(layers, b, 1, generator=g) * 3 + 0.1  # the loss ignores the translation's norm
    return target, target[:, :3] * scale, target[:, 3:].expand(layers, b, 3).clone()


def test_pose_loss_is_zero_at_the_target():
    target, translations, rotations = targets_and_predictions()
    total, parts = mvoformer_loss(translations, rotations, target)
    assert sorted(parts) == sorted(f"loss_{k}{s}" for k in ("trans", "rot", "uncertainty") for s in ("", "_0", "_1"))
    assert max(v.abs().item() for v in parts.values()) < 1e-6 and abs(total.item()) < 1e-6


def test_uncertainty_term_analytic():
    target, translations, rotations = targets_and_predictions()
    us, s = [0.5, 1.0, 2.0], 0.8
    uncertainty = torch.stack([torch.full((4, 1, H, W), u) for u in us])
    similarity = torch.full((4, H, W), s)
    valid = torch.zeros(4, 1, H, W)
    valid[:, :, :3] = 1
    similarity[:, 3:] = -1.0  # invalid tokens must not count
    total, parts = mvoformer_loss(translations, rotations, target, uncertainty, similarity, valid)
    per_layer = [min(max(2 - 2 * s, 0), 1) / (2 * u * u) + 0.8 * max(math.log(u), -5) for u in us]
    for name, value in zip(("loss_uncertainty_0", "loss_uncertainty_1", "loss_uncertainty"), per_layer):
        assert parts[name].item() == pytest.approx(value, abs=1e-6)
    expected = 0.3 * (0.2 * per_layer[0] + 0.3 * per_layer[1] + 1.0 * per_layer[2])
    assert total.item() == pytest.approx(expected, abs=1e-6)


def test_total_weights_the_parts():
    g = torch.Generator().manual_seed(1)
    target, _, _ = targets_and_predictions()
    t, r = torch.randn(3, 4, 3, generator=g), torch.randn(3, 4, 3, generator=g)
    u = torch.rand(3, 4, 1, H, W, generator=g) + 0.1
    sim, valid = torch.rand(4, H, W, generator=g) * 2 - 1, (torch.rand(4, 1, H, W, generator=g) > 0.3).float()
    total, parts = mvoformer_loss(t, r, target, u, sim, valid)
    w = LossWeights()
    expected = sum(lw * (w.translation * parts[f"loss_trans{sf}"] + w.rotation * parts[f"loss_rot{sf}"]
                         + w.uncertainty * parts[f"loss_uncertainty{sf}"])
                   for lw, sf in ((0.2, "_0"), (0.3, "_1"), (1.0, "")))
    assert total.item() == pytest.approx(expected.item(), rel=1e-6)
    assert parts["loss_trans"].item() > 0.1


def test_no_valid_token_gives_zero():
    u = torch.full((2, 1, H, W), 0.5)
    assert uncertainty_loss(u, torch.zeros(2, H, W), torch.zeros(2, 1, H, W)).item() == 0.0
