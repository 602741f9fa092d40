"""The gather sampler reproduces F.grid_sample (bilinear, zero padding) in both conventions."""

import pytest
import torch
import torch.nn.functional as F

from mvoformer.models.sampling import Sampler, bilinear_sample, gather_sample

TOL = 1e-6


def reference(feat, grid, align_corners):
    return F.grid_sample(feat, grid, mode="bilinear", padding_mode="zeros", align_corners=align_corners)


def pixel_grid(x, y, h, w, align_corners):
    """Normalised grid holding the given pixel coordinates (inverse of grid_sample's unnormalize)."""
    if align_corners:
        gx, gy = 2 * x / (w - 1) - 1, 2 * y / (h - 1) - 1
    else:
        gx, gy = (2 * x + 1) / w - 1, (2 * y + 1) / h - 1
    return torch.stack([gx, gy], dim=-1)


@pytest.fixture
def feat():
    g = torch.Generator().manual_seed(0)
    return torch.randn(2, 5, 7, 11, generator=g, dtype=torch.float64)  # non-square


@pytest.mark.parametrize("align_corners", [False, True])
@pytest.mark.parametrize("case", ["random", "integer", "boundary", "far", "non_finite"])
def test_gather_equals_grid_sample(feat, align_corners, case):
    n, _, h, w = feat.shape
    g = torch.Generator().manual_seed(1)
    shape = (n, 6, 9)
    if case == "random":  # covers inside and a margin outside the map
        grid = torch.rand(*shape, 2, generator=g, dtype=torch.float64) * 2.6 - 1.3
    elif case == "integer":  # exactly on pixel centres, including ones just outside
        x = torch.randint(-2, w + 2, shape, generator=g).double()
        y = torch.randint(-2, h + 2, shape, generator=g).double()
        grid = pixel_grid(x, y, h, w, align_corners)
    elif case == "boundary":  # the edges of the map, where one or two taps fall outside
        vals = torch.tensor([-1.0, -0.5, 0.0, w - 1.0, w - 0.5, w - 1e-9, float(w)], dtype=torch.float64)
        x = vals[torch.randint(0, len(vals), shape, generator=g)]
        y = vals[torch.randint(0, len(vals), shape, generator=g)].clamp(max=h)
        grid = pixel_grid(x, y, h, w, align_corners)
    elif case == "far":
        grid = (torch.rand(*shape, 2, generator=g, dtype=torch.float64) - 0.5) * 2e6
    else:  # grid_sample turns inf into NaN (inf * 0 weights); ours gives zero there, as far outside
        grid = torch.rand(*shape, 2, generator=g, dtype=torch.float64) * 2 - 1
        grid[0, 0, :3, 0] = float("inf")
        grid[0, 1, :3, 1] = float("-inf")
        grid[1, 2, :3, 0] = float("nan")
    ref = reference(feat, grid, align_corners)
    if case == "non_finite":
        bad = ~torch.isfinite(grid).all(-1)  # (N, Ho, Wo)
        ref = torch.where(bad[:, None], torch.zeros_like(ref), ref)
    out = gather_sample(feat, grid, align_corners)
    assert out.shape == ref.shape
    torch.testing.assert_close(out, ref, atol=TOL, rtol=0)


@pytest.mark.parametrize("align_corners", [False, True])
def test_float32_and_dispatch(align_corners):
    """In float32 the two differ by rounding only: 1e-6 relative to values of order 1."""
    g = torch.Generator().manual_seed(2)
    feat = torch.randn(3, 4, 13, 10, generator=g)
    grid = torch.rand(3, 8, 5, 2, generator=g) * 2.4 - 1.2
    ref = reference(feat, grid, align_corners)
    for sampler in Sampler:
        out = bilinear_sample(feat, grid, align_corners, sampler)
        torch.testing.assert_close(out, ref, atol=TOL, rtol=TOL)


def test_analytic_midpoint():
    """Halfway between two pixels is their mean; beyond the last pixel centre it fades to zero."""
    feat = torch.tensor([[[[2.0, 4.0, 8.0]]]])  # (1, 1, 1, 3)
    x = torch.tensor([0.5, 1.5, 2.5, -0.25])
    grid = pixel_grid(x, torch.zeros(4), 1, 3, align_corners=False).view(1, 1, 4, 2)
    out = gather_sample(feat, grid, align_corners=False).flatten()
    torch.testing.assert_close(out, torch.tensor([3.0, 6.0, 4.0, 1.5]))
