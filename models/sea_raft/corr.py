"""All-pairs correlation pyramid and its windowed lookup (official ``core/corr.py: CorrBlock``).

Level i correlates fmap1 with fmap2 downsampled i times; the lookup samples a (2r+1)^2 window around
``coords / 2^i`` on every level by bilinear interpolation in pixel units with align_corners=True and zero
padding. Two samplers give the same numbers: F.grid_sample (``Sampler.GRID``) and flat gathers
(``Sampler.GATHER``, no GridSample node in exported graphs).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

from mvoformer.models.sampling import Sampler, bilinear_sample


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
        x = c[..., 0] + dx  # (B*h*w, k, k)
        y = c[..., 1] + dy
        # The official normalisation, kept op for op so grid_sample sees the same floats.
        grid = torch.stack([2 * x / (wi - 1) - 1, 2 * y / (hi - 1) - 1], dim=-1)  # (B*h*w, k, k, 2)
        sampled = bilinear_sample(corr, grid, align_corners=True, sampler=sampler)  # (B*h*w, 1, k, k)
        levels.append(sampled.reshape(b, h, w, k * k))
    return torch.cat(levels, dim=-1).permute(0, 3, 1, 2).contiguous()  # (B, levels*k*k, h, w)
