"""Axial rotary position embedding of DINOv3 (``dinov3/layers/rope_position_encoding.py``, ``attention.py``).

Each head of width D is split in two halves that are rotated together: pair ``(x[j], x[j + D/2])`` turns by
angle ``theta[j]``. The first D/4 angles follow the patch row coordinate, the next D/4 the column:
``theta = 2 pi * coord / period`` with ``period_i = base^(2i / (D/2))``, i = 0..D/4-1, and patch-centre
coordinates ``(arange(0.5, n) / n) * 2 - 1`` in [-1, 1]. Only patch tokens are rotated; the class and
storage tokens in front pass unchanged.

In training mode the official model augments the coordinates (shift, jitter, rescale, each when
configured; the released ViT-S/S+ use rescale 2 only) with draws from torch's global RNG, in the same
order and with the same calls as the official code so that a shared seed gives the same numbers.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from .config import CoordNorm, DINOv3Config

TORCH_DTYPES = {"float32": torch.float32, "float16": torch.float16, "bfloat16": torch.bfloat16}


def rope_periods(head_dim: int, base: float, dtype: torch.dtype = torch.float32) -> Tensor:
    """(head_dim // 4,) periods ``base^(2i / (head_dim / 2))``, computed as the official ``_init_weights``."""
    return base ** (2 * torch.arange(head_dim // 4, dtype=dtype) / (head_dim // 2))


def patch_coords(h: int, w: int, normalize: CoordNorm, dtype: torch.dtype, device: torch.device) -> Tensor:
    """(h*w, 2) patch-centre coordinates (row, column) in [-1, 1], row-major over the patch grid."""
    div_h, div_w = {CoordNorm.SEPARATE: (h, w), CoordNorm.MIN: (min(h, w),) * 2,
                    CoordNorm.MAX: (max(h, w),) * 2}[normalize]
    coords_h = torch.arange(0.5, h, dtype=dtype, device=device) / div_h  # (h,)
    coords_w = torch.arange(0.5, w, dtype=dtype, device=device) / div_w  # (w,)
    coords = torch.stack(torch.meshgrid(coords_h, coords_w, indexing="ij"), dim=-1)  # (h, w, 2)
    return 2.0 * coords.flatten(0, 1) - 1.0  # (h*w, 2)


class RopeEmbedding(nn.Module):
    """sin/cos tables for an h x w patch grid. ``periods`` is a persistent buffer, as in the checkpoints."""

    def __init__(self, config: DINOv3Config) -> None:
        super().__init__()
        self.normalize = config.rope_normalize
        self.shift = config.rope_shift
        self.jitter = config.rope_jitter
        self.rescale = config.rope_rescale
        self.dtype = TORCH_DTYPES[config.rope_dtype]
        self.register_buffer("periods", rope_periods(config.head_dim, config.rope_base, self.dtype))

    def forward(self, h: int, w: int) -> tuple[Tensor, Tensor]:
        """(sin, cos), each (h*w, head_dim) in ``rope_dtype``."""
        coords = patch_coords(h, w, self.normalize, self.dtype, self.periods.device)  # (h*w, 2)
        if self.training:
            coords = self._augment(coords)
        angles = 2 * math.pi * coords[:, :, None] / self.periods[None, None, :]  # (h*w, 2, D/4)
        angles = angles.flatten(1, 2)  # (h*w, D/2): row angles, then column angles
        # cat, not tile: the TorchScript exporter turns tile into an If node (docs/export.md).
        angles = torch.cat((angles, angles), dim=-1)  # (h*w, D)
        return torch.sin(angles), torch.cos(angles)

    def _augment(self, coords: Tensor) -> Tensor:
        """The official training-only augmentations, drawing from the global RNG in the official order."""
        dd = {"dtype": coords.dtype, "device": coords.device}
        if self.shift is not None:  # add U[-shift, shift] per axis
            coords = coords + torch.empty(2, **dd).uniform_(-self.shift, self.shift)[None, :]
        if self.jitter is not None:  # scale each axis by a log-uniform factor in [1/jitter, jitter]
            span = math.log(self.jitter)
            coords = coords * torch.empty(2, **dd).uniform_(-span, span).exp()[None, :]
        if self.rescale is not None:  # scale both axes by one log-uniform factor in [1/rescale, rescale]
            span = math.log(self.rescale)
            coords = coords * torch.empty(1, **dd).uniform_(-span, span).exp()
        return coords


def rotate_half(x: Tensor) -> Tensor:
    """[x1, x2] -> [-x2, x1] over the last dimension's halves."""
    x1, x2 = x.chunk(2, dim=-1)
    return torch.cat((-x2, x1), dim=-1)


def apply_rope(x: Tensor, sin: Tensor, cos: Tensor) -> Tensor:
    """Rotate x (..., n, D) by tables (n, D)."""
    return x * cos + rotate_half(x) * sin
