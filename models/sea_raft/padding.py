"""Replicate padding to a multiple of 8, split evenly (the official ``InputPadder``, mode "sintel")."""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor


def pad_amounts(height: int, width: int) -> tuple[int, int, int, int]:
    """(left, right, top, bottom) bringing (height, width) up to multiples of 8; the odd pixel goes last."""
    pad_h, pad_w = -height % 8, -width % 8
    return pad_w // 2, pad_w - pad_w // 2, pad_h // 2, pad_h - pad_h // 2


def pad_to_multiple_of_8(x: Tensor) -> Tensor:
    """(B, C, H, W) -> (B, C, H', W') with H', W' the next multiples of 8, edge pixels replicated."""
    return F.pad(x, pad_amounts(*x.shape[-2:]), mode="replicate")


def unpad(x: Tensor, height: int, width: int) -> Tensor:
    """Crop a padded (..., H', W') back to the (height, width) that ``pad_to_multiple_of_8`` padded."""
    left, _, top, _ = pad_amounts(height, width)
    return x[..., top : top + height, left : left + width]
