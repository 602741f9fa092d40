"""Deformable attention: the gather sampler equals the grid_sample core, both equal a by-hand loop."""

import pytest
import torch

from mvoformer.models.mvoformer.ms_deform_attn import MSDeformAttn, sample_levels_gather, sample_levels_grid
from mvoformer.models.sampling import Sampler

SHAPES = ((5, 7), (3, 4), (2, 2), (1, 1))


def random_inputs(b=2, lq=6, m=3, d=4, p=3, spread=0.4, dtype=torch.float64, seed=0):
    g = torch.Generator().manual_seed(seed)
    s = sum(h * w for h, w in SHAPES)
    value = torch.randn(b, s, m, d, generator=g, dtype=dtype)
    # Locations spill beyond [0, 1] so that zero padding and partly outside taps are exercised.
    locations = torch.rand(b, lq, m, len(SHAPES), p, 2, generator=g, dtype=dtype) * (1 + 2 * spread) - spread
    weights = torch.rand(b, lq, m, len(SHAPES), p, generator=g, dtype=dtype)
    return value, locations, weights


def by_hand(value, locations, weights):
    """Per-point bilinear interpolation at x = loc * w - 0.5 with zeros outside, summed with weights."""
    b, _, m, d = value.shape
    _, lq, _, levels, points, _ = locations.shape
    out = torch.zeros(b, lq, m, d, dtype=value.dtype)
    starts = [0]
    for h, w in SHAPES:
        starts.append(starts[-1] + h * w)
    for n in range(b):
        for q in range(lq):
            for head in range(m):
                for lvl, (h, w) in enumerate(SHAPES):
                    for pt in range(points):
                        x = locations[n, q, head, lvl, pt, 0].item() * w - 0.5
                        y = locations[n, q, head, lvl, pt, 1].item() * h - 0.5
                        x0, y0 = int(torch.floor(torch.tensor(x))), int(torch.floor(torch.tensor(y)))
                        acc = torch.zeros(d, dtype=value.dtype)
                        for xi, yi in ((x0, y0), (x0 + 1, y0), (x0, y0 + 1), (x0 + 1, y0 + 1)):
                            if 0 <= xi < w and 0 <= yi < h:
                                wt = (1 - abs(x - xi)) * (1 - abs(y - yi))
                                acc += wt * value[n, starts[lvl] + yi * w + xi, head]
                        out[n, q, head] += weights[n, q, head, lvl, pt] * acc
    return out.reshape(b, lq, m * d)


def test_grid_core_equals_by_hand():
    value, locations, weights = random_inputs(b=1, lq=3, m=2, d=3, p=2)
    torch.testing.assert_close(sample_levels_grid(value, SHAPES, locations, weights),
                               by_hand(value, locations, weights), atol=1e-12, rtol=0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gather_equals_grid(seed):
    value, locations, weights = random_inputs(seed=seed)
    grid = sample_levels_grid(value, SHAPES, locations, weights)
    gather = sample_levels_gather(value, SHAPES, locations, weights)
    assert grid.abs().max() > 0.1
    torch.testing.assert_close(gather, grid, atol=1e-12, rtol=0)


def test_gather_on_pixel_centres_and_borders():
    """Exact pixel centres, the half-pixel border and far outside: the cases where floors matter."""
    value, _, weights = random_inputs(p=4)
    b, lq, m = 2, 6, 3
    locs = []
    for h, w in SHAPES:
        g = torch.Generator().manual_seed(h * 10 + w)
        ix = torch.randint(-1, w + 1, (b, lq, m, 4), generator=g).double()
        iy = torch.randint(-1, h + 1, (b, lq, m, 4), generator=g).double()
        locs.append(torch.stack([(ix + 0.5) / w, (iy + 0.5) / h], -1))
    locations = torch.stack(locs, dim=3)
    locations[0, 0, 0, 0, 0] = torch.tensor([0.0, 0.0])  # exactly the map's corner
    locations[0, 0, 0, 0, 1] = torch.tensor([7.0, -9.0])  # far outside
    torch.testing.assert_close(sample_levels_gather(value, SHAPES, locations, weights),
                               sample_levels_grid(value, SHAPES, locations, weights), atol=1e-12, rtol=0)


def test_module_samplers_agree_float32():
    torch.manual_seed(0)
    grid = MSDeformAttn(32, len(SHAPES), 4, 3, Sampler.GRID)
    gather = MSDeformAttn(32, len(SHAPES), 4, 3, Sampler.GATHER)
    with torch.no_grad():
        for p in grid.parameters():
            p.normal_(0, 0.3)  # large offsets reach outside the maps
    gather.load_state_dict(grid.state_dict())
    s = sum(h * w for h, w in SHAPES)
    query, memory = torch.randn(2, 9, 32), torch.randn(2, s, 32)
    ref = torch.rand(2, 9, len(SHAPES), 2)
    out = grid(query, ref, memory, SHAPES)
    assert out.shape == (2, 9, 32)
    torch.testing.assert_close(gather(query, ref, memory, SHAPES), out, atol=2e-6, rtol=0)


def test_memory_length_mismatch_is_named():
    attn = MSDeformAttn(8, 2, 2, 1)
    with pytest.raises(ValueError, match="memory length 5"):
        attn(torch.randn(1, 3, 8), torch.rand(1, 3, 2, 2), torch.randn(1, 5, 8), ((2, 2), (1, 2)))
