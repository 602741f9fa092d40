"""Bilinear sampling with zero padding, computed two ways that give the same numbers.

``Sampler.GRID`` is PyTorch's ``F.grid_sample`` (fast to train with). ``Sampler.GATHER`` computes the
same four-tap interpolation from flat index gathers only, so that the exported graphs contain no
GridSample: TensorRT miscompiles it inside deformable decoders, the WebGPU EP computes it wrong and
several NPUs lack it (docs/export.md). Written by hand because no library offers a gather-only sampler
that reproduces grid_sample bit for bit; the tap weights use grid_sample's own formulas so the two agree
to float rounding.

The exported graphs use the pieces, not ``gather_sample``: the deformable attention gathers the
``bilinear_taps`` of all levels at once (mvoformer/ms_deform_attn.py) and Sea-RAFT's window lookup
``unnormalize``s one tap per window and blends whole windows (sea_raft/corr.py: window_gather).
``gather_sample`` is the general (N, C, H, W) form: the training-side token warp (mvoformer/warp.py)
takes either sampler through ``bilinear_sample``, and tests/test_sampling.py pins the taps to grid_sample
through it.
"""

from __future__ import annotations

from enum import Enum

import torch
import torch.nn.functional as F
from torch import Tensor


class Sampler(str, Enum):
    GRID = "grid_sample"
    GATHER = "gather"


def unnormalize(coord: Tensor, size: int, align_corners: bool) -> Tensor:
    """grid_sample's map from [-1, 1] to pixel coordinates (pixel centres at integers)."""
    if align_corners:
        return ((coord + 1) / 2) * (size - 1)
    return ((coord + 1) * size - 1) / 2


def bilinear_taps(x: Tensor, y: Tensor, height: int, width: int) -> tuple[Tensor, Tensor]:
    """The four corners of bilinear interpolation at pixel coordinates ``(x, y)``, zero outside.

    x, y: (...) float pixel coordinates. Returns ``index`` (..., 4) int64, the flat ``row * width + col``
    of each corner clamped into the map, and ``weight`` (..., 4), zero for corners outside the map.
    Corner order: (x0, y0), (x1, y0), (x0, y1), (x1, y1).
    """
    # A finite band keeps floor() and the int64 cast defined for NaN, inf and huge values; any value
    # beyond the band has all four corners outside, exactly as at the band's edge.
    x = torch.nan_to_num(x, nan=-2.0).clamp(-2.0, width + 1.0)
    y = torch.nan_to_num(y, nan=-2.0).clamp(-2.0, height + 1.0)
    x0 = torch.floor(x)
    y0 = torch.floor(y)
    # Weights from the unclamped corners, in grid_sample's arithmetic: (x0 + 1 - x), (x - x0).
    wx0, wx1 = (x0 + 1) - x, x - x0
    wy0, wy1 = (y0 + 1) - y, y - y0
    x0i = x0.to(torch.int64)
    y0i = y0.to(torch.int64)
    x1i, y1i = x0i + 1, y0i + 1

    def corner(xi: Tensor, yi: Tensor, w: Tensor) -> tuple[Tensor, Tensor]:
        inside = (xi >= 0) & (xi < width) & (yi >= 0) & (yi < height)
        flat = yi.clamp(0, height - 1) * width + xi.clamp(0, width - 1)
        return flat, w * inside.to(w.dtype)

    taps = [corner(x0i, y0i, wx0 * wy0), corner(x1i, y0i, wx1 * wy0),
            corner(x0i, y1i, wx0 * wy1), corner(x1i, y1i, wx1 * wy1)]
    index = torch.stack([t[0] for t in taps], dim=-1)
    weight = torch.stack([t[1] for t in taps], dim=-1)
    return index, weight


def gather_sample(feat: Tensor, grid: Tensor, align_corners: bool) -> Tensor:
    """``F.grid_sample(feat, grid, 'bilinear', 'zeros', align_corners)`` from gathers only.

    feat (N, C, H, W), grid (N, Ho, Wo, 2) holding normalised (x, y). Returns (N, C, Ho, Wo).
    """
    n, c, h, w = feat.shape
    _, ho, wo, _ = grid.shape
    x = unnormalize(grid[..., 0], w, align_corners)
    y = unnormalize(grid[..., 1], h, align_corners)
    index, weight = bilinear_taps(x, y, h, w)  # (N, Ho, Wo, 4)
    # One flat Gather(axis=0) over an (N*H*W, C) table: no index expansion over channels.
    table = feat.flatten(2).transpose(1, 2).reshape(n * h * w, c)  # (N*H*W, C)
    offset = (torch.arange(n, device=feat.device) * (h * w)).view(n, 1, 1, 1)
    # index_select exports as Gather(axis=0); table[index] would become GatherND.
    taps = torch.index_select(table, 0, (index + offset).reshape(-1)).view(n, ho, wo, 4, c)
    out = (taps * weight.unsqueeze(-1)).sum(dim=3)  # (N, Ho, Wo, C)
    return out.permute(0, 3, 1, 2)


def bilinear_sample(feat: Tensor, grid: Tensor, align_corners: bool, sampler: Sampler) -> Tensor:
    """Bilinear sampling with zero padding by the chosen sampler; same contract as ``gather_sample``."""
    if Sampler(sampler) is Sampler.GRID:
        return F.grid_sample(feat, grid, mode="bilinear", padding_mode="zeros", align_corners=align_corners)
    return gather_sample(feat, grid, align_corners)
