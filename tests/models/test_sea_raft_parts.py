"""Sea-RAFT parts against analytic cases: padding, pyramid, windowed lookup (both samplers), upsampling."""

import math

import pytest
import torch
import torch.nn.functional as F

from mvoformer.models.sampling import Sampler
from mvoformer.models.sea_raft import SeaRAFTConfig, laplace_mixture, pad_amounts, pad_to_multiple_of_8, unpad
from mvoformer.models.sea_raft.corr import correlation_pyramid, halve, lookup, window_offsets
from mvoformer.models.sea_raft.upsample import convex_upsample, neighbourhood3x3


@pytest.mark.parametrize("size, pads", [((480, 640), (0, 0, 0, 0)), ((376, 1241), (3, 4, 0, 0)),
                                        ((61, 75), (2, 3, 1, 2)), ((57, 64), (0, 0, 3, 4))])
def test_pad_amounts_split_evenly(size, pads):
    assert pad_amounts(*size) == pads
    left, right, top, bottom = pads
    assert (size[0] + top + bottom) % 8 == 0 and (size[1] + left + right) % 8 == 0


def test_pad_replicates_edges_and_unpad_inverts():
    x = torch.arange(2 * 3 * 61 * 75, dtype=torch.float32).view(2, 3, 61, 75)
    p = pad_to_multiple_of_8(x)
    assert p.shape == (2, 3, 64, 80)
    left, _, top, _ = pad_amounts(61, 75)
    assert torch.equal(p[:, :, :top, left:left + 75], x[:, :, :1].expand(-1, -1, top, -1))  # top rows = row 0
    assert torch.equal(p[:, :, top:top + 61, -1], x[:, :, :, -1])  # last columns = column 74
    assert torch.equal(p[:, :, -1, -1], x[:, :, -1, -1])
    assert torch.equal(unpad(p, 61, 75), x)


@pytest.mark.parametrize("size", [(60, 80), (47, 156), (7, 9)])
def test_halve_is_the_official_bilinear_downsampling(size):
    f = torch.randn(2, 5, *size, generator=torch.Generator().manual_seed(0)) * 3
    ref = F.interpolate(f, scale_factor=0.5, mode="bilinear", align_corners=False)
    out = halve(f)
    assert out.shape == ref.shape
    torch.testing.assert_close(out, ref, rtol=0, atol=2e-6)


def test_correlation_pyramid_levels():
    g = torch.Generator().manual_seed(1)
    f1, f2 = torch.randn(2, 16, 6, 10, generator=g), torch.randn(2, 16, 6, 10, generator=g)
    pyr = correlation_pyramid(f1, f2, 3)
    assert [p.shape for p in pyr] == [(120, 1, 6, 10), (120, 1, 3, 5), (120, 1, 1, 2)]
    ref0 = torch.einsum("bchw,bcyx->bhwyx", f1, f2).reshape(120, 1, 6, 10) / 4.0
    torch.testing.assert_close(pyr[0], ref0, rtol=1e-5, atol=1e-5)
    ref2 = torch.einsum("bchw,bcyx->bhwyx", f1, halve(halve(f2))).reshape(120, 1, 1, 2) / math.sqrt(16)
    torch.testing.assert_close(pyr[2], ref2, rtol=1e-5, atol=1e-5)


def linear_pyramid(b, h, w, levels):
    """Volumes whose value at (y, x) is 100 x + y at every level: bilinear sampling reproduces it exactly."""
    out = []
    for i in range(levels):
        hi, wi = h >> i, w >> i
        ys, xs = torch.meshgrid(torch.arange(hi, dtype=torch.float64), torch.arange(wi, dtype=torch.float64), indexing="ij")
        out.append((100 * xs + ys).expand(b * h * w, 1, hi, wi).clone())
    return tuple(out)


@pytest.mark.parametrize("sampler", list(Sampler))
def test_lookup_channel_order_is_official(sampler):
    """Channel level * k^2 + a * k + b samples (x/2^level + a - r, y/2^level + b - r): x offset slowest."""
    b, h, w, r, levels = 1, 16, 20, 2, 2
    k = 2 * r + 1
    pyr = linear_pyramid(b, h, w, levels)
    coords = torch.zeros(b, 2, h, w, dtype=torch.float64)
    coords[:, 0], coords[:, 1] = 9.25, 7.5  # inside every window on both levels
    out = lookup(pyr, coords, r, sampler)
    assert out.shape == (b, levels * k * k, h, w)
    for level in range(levels):
        for a in range(k):
            for c in range(k):
                x, y = 9.25 / 2**level + a - r, 7.5 / 2**level + c - r
                assert out[0, level * k * k + a * k + c, 3, 4].item() == pytest.approx(100 * x + y, abs=1e-9)
    dx, dy = window_offsets(r, coords)
    assert dx[0, 4].item() == -r and dy[0, 4].item() == r


@pytest.mark.parametrize("sampler", list(Sampler))
def test_lookup_pads_with_zeros(sampler):
    pyr = linear_pyramid(1, 8, 8, 1)
    coords = torch.full((1, 2, 8, 8), 100.0, dtype=torch.float64)  # far outside: every tap reads zero
    assert lookup(pyr, coords, 1, sampler).abs().max().item() == 0.0
    coords = torch.zeros(1, 2, 8, 8, dtype=torch.float64)  # at (0, 0): offsets -1 fall outside
    out = lookup(pyr, coords, 1, sampler)[0, :, 0, 0].view(3, 3)  # [a (x), b (y)]
    # outside up to the rounding of the official pixel -> [-1, 1] -> pixel round trip
    assert out[0].abs().max().item() < 1e-12 and out[:, 0].abs().max().item() < 1e-12
    assert out[2, 2].item() == pytest.approx(101.0)


def test_gather_lookup_reads_zeros_at_non_finite_and_huge_centres():
    """The exported (gather) lookup keeps its integer indices defined: such centres read zeros, as far outside."""
    pyr = linear_pyramid(1, 8, 8, 2)
    coords = torch.full((1, 2, 8, 8), 3.0, dtype=torch.float64)
    coords[0, 0, 0, :4] = torch.tensor([float("nan"), float("inf"), -float("inf"), 1e30])
    coords[0, 1, 1, :4] = torch.tensor([float("nan"), float("inf"), -float("inf"), -1e30])
    out = lookup(pyr, coords, 1, Sampler.GATHER)  # (1, 18, 8, 8)
    assert out[0, :, :2, :4].abs().max().item() == 0.0
    assert out[0, :, 2:].abs().min().item() > 0.0  # elsewhere inside: the linear map's values


def test_gather_lookup_equals_grid_lookup():
    g = torch.Generator().manual_seed(2)
    f1, f2 = torch.randn(2, 32, 12, 16, generator=g), torch.randn(2, 32, 12, 16, generator=g)
    pyr = correlation_pyramid(f1, f2, 3)
    # centres inside, on pixel centres, on the border and beyond it
    coords = torch.rand(2, 2, 12, 16, generator=g) * torch.tensor([22.0, 18.0]).view(1, 2, 1, 1) - 3.0
    coords[0, :, :2] = coords[0, :, :2].round()
    grid = lookup(pyr, coords, 4, Sampler.GRID)
    gather = lookup(pyr, coords, 4, Sampler.GATHER)
    assert grid.abs().max() > 1.0
    # The gather path places taps at x0 + a exactly; grid_sample recomputes each tap from its normalised
    # coordinate, whose float32 rounding (~1e-6 px at these sizes) times the map's slope is the difference.
    torch.testing.assert_close(gather, grid, rtol=0, atol=5e-6)


def test_neighbourhood_is_unfold():
    x = torch.randn(2, 3, 5, 7, generator=torch.Generator().manual_seed(3))
    ref = F.unfold(x, 3, padding=1).view(2, 3, 9, 5, 7)
    assert torch.equal(neighbourhood3x3(x), ref)


def test_convex_upsample_analytic():
    g = torch.Generator().manual_seed(4)
    data = torch.randn(1, 3, 4, 5, generator=g, dtype=torch.float64)
    # Equal logits: every sub-pixel is the mean of the zero-padded 3x3 neighbourhood.
    up = convex_upsample(data, torch.zeros(1, 576, 4, 5, dtype=torch.float64))
    mean = F.avg_pool2d(data, 3, stride=1, padding=1, count_include_pad=True)
    torch.testing.assert_close(up, mean.repeat_interleave(8, 2).repeat_interleave(8, 3))
    # All weight on the centre (k = 4): nearest upsampling.
    mask = torch.full((1, 9, 64, 4, 5), -1e4, dtype=torch.float64)
    mask[:, 4] = 0.0
    up = convex_upsample(data, mask.view(1, 576, 4, 5))
    torch.testing.assert_close(up, data.repeat_interleave(8, 2).repeat_interleave(8, 3))
    # Sub-pixel (sy, sx) = (1, 6) of coarse (2, 3) taking its right neighbour (k = 5) only.
    mask = torch.zeros(1, 9, 8, 8, 4, 5, dtype=torch.float64)
    mask[0, :, 1, 6, 2, 3] = -1e4
    mask[0, 5, 1, 6, 2, 3] = 0.0
    up = convex_upsample(data, mask.view(1, 576, 4, 5))
    torch.testing.assert_close(up[0, :, 2 * 8 + 1, 3 * 8 + 6], data[0, :, 2, 4])


def test_laplace_mixture_clamps():
    info = torch.tensor([1.0, -2.0, 12.0, 3.0]).view(1, 4, 1, 1)
    logits, log_b = laplace_mixture(info, SeaRAFTConfig())
    assert logits.flatten().tolist() == [1.0, -2.0] and log_b.flatten().tolist() == [10.0, 0.0]
    info = torch.tensor([0.0, 0.0, -5.0, -3.0]).view(1, 4, 1, 1)
    assert laplace_mixture(info, SeaRAFTConfig(var_min=-2.0))[1].flatten().tolist() == [0.0, -2.0]
    assert laplace_mixture(info, SeaRAFTConfig(use_var=False))[1].abs().sum().item() == 0.0
