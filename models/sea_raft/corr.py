"""All-pairs correlation pyramid and its windowed lookup (official ``core/corr.py: CorrBlock``).

Level i correlates fmap1 with fmap2 downsampled i times; the lookup samples a (2r+1)^2 window around
``coords / 2^i`` on every level by bilinear interpolation in pixel units with align_corners=True and zero
padding. Two samplers give the same numbers: F.grid_sample (``Sampler.GRID``) and flat gathers
(``Sampler.GATHER``, no GridSample node in exported graphs).

The gather path uses what grid_sample cannot: the window's offsets are integers, so all (2r+1)^2 taps of a
pixel share one pair of bilinear weights. It gathers one (2r+2)^2 block of integer cells per pixel and
level and blends neighbouring cells once, instead of four weighted corners per tap: 100 gathers instead
of 324, and no per-tap index arithmetic (a third of the flow graph's time on ORT CPU).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

from mvoformer.models.sampling import Sampler, bilinear_sample, unnormalize


def halve(fmap: Tensor) -> Tensor:
    """fmap2's next pyramid level: (B, C, h, w) -> (B, C, h // 2, w // 2).

    The official code uses bilinear interpolation with scale_factor 0.5 and align_corners=False. With
    the scale given, PyTorch samples source pixel 2i + 0.5, i.e. the mean of pixels 2i and 2i + 1 in
    each axis, dropping a last odd row/column: exactly a 2x2 average pool (equal up to float rounding).
    The pool exports as AveragePool; a Resize would be traced with explicit output sizes, which for odd
    sizes changes its scale to out/in and its numbers.
    """
    return F.avg_pool2d(fmap, kernel_size=2, stride=2)


def correlation_pyramid(fmap1: Tensor, fmap2: Tensor, levels: int) -> tuple[Tensor, ...]:
    """All-pairs correlation of fmap1 (B, C, h, w) with each level of fmap2's pyramid.

    Returns ``levels`` volumes, level i of shape (B*h*w, 1, h_i, w_i): for every pixel of fmap1 the map of
    ``<f1, f2> / sqrt(C)`` over fmap2 at 1/2^i of its size.
    """
    b, c, h, w = fmap1.shape
    f1 = fmap1.flatten(2).transpose(1, 2)  # (B, h*w, C)
    pyramid = []
    for level in range(levels):
        if level > 0:
            fmap2 = halve(fmap2)
        h2, w2 = fmap2.shape[-2:]
        corr = torch.matmul(f1, fmap2.flatten(2)) / math.sqrt(c)  # (B, h*w, h2*w2)
        pyramid.append(corr.reshape(b * h * w, 1, h2, w2))
    return tuple(pyramid)


def window_offsets(radius: int, like: Tensor) -> tuple[Tensor, Tensor]:
    """The window's (dx, dy), each (2r+1, 2r+1), in the official channel order.

    The official code adds ``stack(meshgrid(dy, dx), -1)`` to (x, y): the first meshgrid output (varying
    along rows) lands on x. So window cell [a, b] samples (x + a - r, y + b - r), and the flattened
    channel a * (2r+1) + b has its x offset varying slowest.
    """
    d = torch.arange(-radius, radius + 1, dtype=like.dtype, device=like.device)
    k = 2 * radius + 1
    return d.view(k, 1).expand(k, k), d.view(1, k).expand(k, k)


def lookup(pyramid: tuple[Tensor, ...], coords: Tensor, radius: int, sampler: Sampler) -> Tensor:
    """Sample every pyramid level in a window around ``coords``.

    pyramid: from ``correlation_pyramid``; coords (B, 2, h, w) pixel (x, y) in fmap2 at 1/8, for every
    pixel of fmap1. Returns (B, levels * (2r+1)^2, h, w): level-major, then the window in
    ``window_offsets`` order.
    """
    b, _, h, w = coords.shape
    k = 2 * radius + 1
    dx, dy = window_offsets(radius, coords)
    centre = coords.permute(0, 2, 3, 1).reshape(b * h * w, 1, 1, 2)  # (B*h*w, 1, 1, 2)
    levels = []
    for i, corr in enumerate(pyramid):
        hi, wi = corr.shape[-2:]
        c = centre / 2**i
        if Sampler(sampler) is Sampler.GRID:
            grid = _official_grid(c[..., 0] + dx, c[..., 1] + dy, hi, wi)  # (B*h*w, k, k, 2)
            sampled = bilinear_sample(corr, grid, align_corners=True, sampler=Sampler.GRID)  # (B*h*w, 1, k, k)
        else:
            # The window's first tap (offsets -r, -r) only, through the round trip grid_sample makes: the
            # same floats as its grid entry [0, 0], without normalising the k*k taps window_gather never reads.
            first = _official_grid(c[:, 0, 0, 0] - radius, c[:, 0, 0, 1] - radius, hi, wi)  # (B*h*w, 2)
            x0 = unnormalize(first[:, 0], wi, align_corners=True)
            y0 = unnormalize(first[:, 1], hi, align_corners=True)
            sampled = window_gather(corr, x0, y0, k)  # (B*h*w, k, k): [a (x), b (y)]
        levels.append(sampled.reshape(b, h, w, k * k))
    return torch.cat(levels, dim=-1).permute(0, 3, 1, 2).contiguous()  # (B, levels*k*k, h, w)


def _official_grid(x: Tensor, y: Tensor, height: int, width: int) -> Tensor:
    """Pixel (x, y) (...) -> grid_sample's (..., 2) with align_corners=True, op for op as the official code
    writes it, so that grid_sample sees the same floats."""
    return torch.stack([2 * x / (width - 1) - 1, 2 * y / (height - 1) - 1], dim=-1)


def window_gather(corr: Tensor, x: Tensor, y: Tensor, k: int) -> Tensor:
    """Bilinear samples of a k x k window of unit steps starting at pixel (x, y), zero outside.

    corr (N, 1, H, W); x, y (N,) the window's first tap. Returns (N, k, k) with [a, b] sampled at
    (x + a, y + b), exactly grid_sample's align_corners=True values for those points.

    The cells are gathered column-major ([x, y]), the order the result is indexed in, so that no
    Transpose of the window follows (16 of them per pair at 480x640: 4 % of the flow graph's kernel time
    on ORT CPU). Same arithmetic in the same order as a row-major gather: the same values.
    """
    n, _, hh, ww = corr.shape
    # A finite band keeps floor and the int64 cast defined; beyond it every cell is outside anyway.
    x = torch.nan_to_num(x, nan=-k - 2.0).clamp(-k - 2.0, ww + 1.0)
    y = torch.nan_to_num(y, nan=-k - 2.0).clamp(-k - 2.0, hh + 1.0)
    fx0, fy0 = torch.floor(x), torch.floor(y)
    wx1, wy1 = (x - fx0).view(n, 1, 1), (y - fy0).view(n, 1, 1)
    wx0, wy0 = (fx0 + 1 - x).view(n, 1, 1), (fy0 + 1 - y).view(n, 1, 1)
    steps = torch.arange(k + 1, device=corr.device)
    cols = fx0.to(torch.int64).view(n, 1) + steps  # (N, k+1)
    rows = fy0.to(torch.int64).view(n, 1) + steps
    inside = ((cols >= 0) & (cols < ww)).unsqueeze(2) & ((rows >= 0) & (rows < hh)).unsqueeze(1)  # (N, k+1, k+1)
    flat = (torch.arange(n, device=corr.device) * (hh * ww)).view(n, 1, 1) \
        + cols.clamp(0, ww - 1).unsqueeze(2) + rows.clamp(0, hh - 1).unsqueeze(1) * ww  # (N, k+1, k+1)
    # One flat Gather(axis=0) over the volume as it lies in memory (no table copy).
    cells = torch.index_select(corr.reshape(-1), 0, flat.reshape(-1)).view(n, k + 1, k + 1)
    cells = cells * inside.to(cells.dtype)  # [col (x), row (y)]
    across = wx0 * cells[:, :k] + wx1 * cells[:, 1:]  # (N, k [a], k+1): blend along x
    return wy0 * across[:, :, :k] + wy1 * across[:, :, 1:]  # (N, k [a], k [b]): blend along y
