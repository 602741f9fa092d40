"""RandomResizeCropV2 and colour jitter: flow, frames and intrinsics stay consistent; draws follow the seed."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mvoformer.models.training.augment import (CropPlan, augment_pair, color_jitter, draw_crop, jitter_factors,
                                               resize_crop)
from mvoformer.models.training.config import AugmentConfig
from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.preprocess import intrinsics_layer

H, W = 60, 80
K = (50.0, 55.0, 37.3, 28.9)
ALPHA, BETA = 0.03, -0.02  # flow = (ALPHA (u - cx + 0.5), BETA (v - cy + 0.5)): a zoom-like field
GEOMETRY_ONLY = AugmentConfig(brightness=0.0, contrast=0.0, saturation=0.0)
MARGIN = 3  # border pixels whose bilinear taps are clamped by the resampling


def affine_sample():
    u = torch.arange(W, dtype=torch.float64).view(1, W).expand(H, W)
    v = torch.arange(H, dtype=torch.float64).view(H, 1).expand(H, W)
    flow = torch.stack([ALPHA * (u - K[2] + 0.5), BETA * (v - K[3] + 0.5)]).float()  # (2, H, W)
    img1 = torch.stack([1.5 * u + 0.7 * v + 20, 0.4 * u + 2.0 * v + 10, 100 + 0.0 * u]).float()  # affine intensities
    return img1, img1.clone(), flow


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("keep_center,fix_ratio", [(False, False), (True, True)])
def test_flow_follows_the_intrinsics_exactly(seed, keep_center, fix_ratio):
    img1, img2, flow = affine_sample()
    config = AugmentConfig(keep_center=keep_center, fix_ratio=fix_ratio, brightness=0, contrast=0, saturation=0)
    o1, _, oflow, k = augment_pair(img1, img2, flow, K, config, np.random.default_rng(seed), (H, W))
    layer = torch.from_numpy(intrinsics_layer(H, W, Intrinsics(*k)))  # (2, H, W): ((u - cx' + .5) / fx', ...)
    expected = torch.stack([ALPHA * k[0] * layer[0], BETA * k[1] * layer[1]])  # the field in the new camera
    inner = (slice(None), slice(MARGIN, -MARGIN), slice(MARGIN, -MARGIN))
    assert torch.allclose(oflow[inner], expected[inner], atol=2e-4)
    # The frames went through the same map: an affine intensity is exactly resampled at the source points.
    rx, ry = k[0] / K[0], k[1] / K[1]
    u_src = (torch.arange(W) + 0.5 - k[2]) / rx + K[2] - 0.5
    v_src = (torch.arange(H) + 0.5 - k[3]) / ry + K[3] - 0.5
    want = 1.5 * u_src.view(1, W) + 0.7 * v_src.view(H, 1) + 20
    assert torch.allclose(o1[0][inner[1:]], want[inner[1:]].float(), atol=2e-3)


def test_zoom_really_happens_and_the_plan_matches_the_official_formulas():
    rng = np.random.default_rng(3)
    plan = draw_crop(rng, (H, W), (H, W), max_scale=2.5)
    rng = np.random.default_rng(3)
    s_w, s_h = rng.random() * 1.5 + 1, rng.random() * 1.5 + 1
    crop_w, crop_h = int(np.ceil(s_w * W / (0.5 * rng.random() + 1))), int(np.ceil(s_h * H / (0.5 * rng.random() + 1)))
    assert (plan.scale_w, plan.scale_h, plan.crop_w, plan.crop_h) == (s_w, s_h, crop_w, crop_h)
    up = max(H / crop_h, W / crop_w)
    assert plan.size_2 == ((round(crop_h * up), round(crop_w * up)) if up > 1 else (crop_h, crop_w))
    fx, fy, cx, cy = plan.intrinsics(K)
    r2x = plan.size_2[1] / plan.crop_w
    assert fx == pytest.approx(K[0] * s_w * r2x) and cx == pytest.approx((K[2] * s_w - plan.x1) * r2x - plan.x2)
    assert fx > K[0]  # the official crop only zooms in


def test_window_is_kept_inside_the_resized_image():
    """ceil(n / c) > floor(n) for c near 1: the window is clipped instead of coming out short."""
    for seed in range(400):
        plan = draw_crop(np.random.default_rng(seed), (47, 61), (47, 61), max_scale=2.5)
        assert plan.x1 + plan.crop_w <= int(np.floor(plan.scale_w * 61))
        assert plan.y1 + plan.crop_h <= int(np.floor(plan.scale_h * 47))
        assert resize_crop(torch.zeros(1, 47, 61), plan).shape == (1, 47, 61)


def test_known_plan_is_a_plain_crop_when_scale_is_one():
    plan = CropPlan(1.0, 1.0, 5, 3, 70, 50, (50, 70), 7, 4, (40, 60))
    x = torch.arange(H * W, dtype=torch.float32).view(1, H, W)
    assert torch.equal(resize_crop(x, plan), x[:, 7:47, 12:72])
    assert plan.intrinsics(K) == pytest.approx((K[0], K[1], K[2] - 12, K[3] - 7))


def test_jitter_is_identical_on_both_frames_and_follows_the_formula():
    rng = np.random.default_rng(0)
    img = torch.from_numpy(rng.uniform(0, 255, (3, H, W)).astype(np.float32))
    config = AugmentConfig(enabled=True, max_scale=1.0)
    o1, o2, _, _ = augment_pair(img, img.clone(), None, K, config, np.random.default_rng(11), (H, W))
    assert torch.equal(o1, o2)
    b, c, s = jitter_factors(np.random.default_rng(5), 0.2, 0.2, 0.1)
    assert 0.8 <= b <= 1.2 and 0.8 <= c <= 1.2 and 0.9 <= s <= 1.1 and len({b, c, s}) == 3
    x = img.double().numpy() * b
    mean = x.mean(axis=(1, 2), keepdims=True)
    x = (x - mean) * c + mean
    grey = 0.299 * x[0] + 0.587 * x[1] + 0.114 * x[2]
    x = np.clip((x - grey) * s + grey, 0, 255)
    assert np.allclose(color_jitter(img, (b, c, s)).numpy(), x, atol=1e-3)


def test_no_draw_for_a_zero_delta():
    """As the official _rand_factor: delta 0 returns 1 without consuming the generator."""
    a, b = np.random.default_rng(1), np.random.default_rng(1)
    assert jitter_factors(a, 0.0, 0.2, 0.0) == (1.0, 1 + (b.random() * 2 - 1) * 0.2, 1.0)


def test_same_seed_same_sample_other_seed_other_sample():
    img1, img2, flow = affine_sample()
    run = lambda seed: augment_pair(img1, img2, flow, K, AugmentConfig(), np.random.default_rng(seed), (H, W))
    a, b, c = run(7), run(7), run(8)
    assert all(torch.equal(x, y) for x, y in zip(a[:3], b[:3])) and a[3] == b[3]
    assert not torch.equal(a[0], c[0]) and a[3] != c[3]
