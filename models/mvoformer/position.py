"""Sine position embedding of a feature map with no padding (DETR's `PositionEmbeddingSine`).

The official masks are all False, so the cumulative sums reduce to 1..H and 1..W; the arithmetic is
kept operation for operation (normalise by the last value + 1e-6, times 2 pi) so the numbers agree.
Depends on static sizes only: an exporter folds it to a constant.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor


def sine_position(height: int, width: int, dim: int, temperature: float = 10000.0,
                  device: torch.device | None = None) -> Tensor:
    """(1, dim, height, width): channels [y features (dim/2), x features (dim/2)], each sin/cos interleaved."""
    num_feats = dim // 2
    scale = 2 * math.pi
    eps = 1e-6
    y = torch.arange(1, height + 1, dtype=torch.float32, device=device).view(height, 1).expand(height, width)
    x = torch.arange(1, width + 1, dtype=torch.float32, device=device).view(1, width).expand(height, width)
    y = y / (y[-1:, :] + eps) * scale
    x = x / (x[:, -1:] + eps) * scale
    dim_t = torch.arange(num_feats, dtype=torch.float32, device=device)
    dim_t = temperature ** (2 * (dim_t // 2) / num_feats)
    pos_x = x[:, :, None] / dim_t  # (H, W, num_feats)
    pos_y = y[:, :, None] / dim_t
    pos_x = torch.stack((pos_x[:, :, 0::2].sin(), pos_x[:, :, 1::2].cos()), dim=3).flatten(2)
    pos_y = torch.stack((pos_y[:, :, 0::2].sin(), pos_y[:, :, 1::2].cos()), dim=3).flatten(2)
    return torch.cat((pos_y, pos_x), dim=2).permute(2, 0, 1).unsqueeze(0)  # (1, dim, H, W)
