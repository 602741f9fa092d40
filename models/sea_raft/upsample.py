"""Convex upsampling by 8 (official ``RAFT.upsample_data``): each output pixel is a softmax-weighted
combination of the 3x3 neighbourhood of its coarse pixel."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

FACTOR = 8


def neighbourhood3x3(x: Tensor) -> Tensor:
    """(B, C, h, w) -> (B, C, 9, h, w): the zero-padded 3x3 neighbours, row-major (F.unfold's order).

    Built from slices rather than F.unfold so that the exported graph holds Slice/Concat only (no Im2Col
    decomposition); the values are copies, identical to unfold's.
    """
    h, w = x.shape[-2:]
    padded = F.pad(x, (1, 1, 1, 1))
    taps = [padded[:, :, dy : dy + h, dx : dx + w] for dy in range(3) for dx in range(3)]
    return torch.stack(taps, dim=2)


def convex_upsample(data: Tensor, mask: Tensor) -> Tensor:
    """Upsample data (B, C, h, w) by 8 with mask (B, 9*64, h, w) of logits -> (B, C, 8h, 8w).

    Mask channel ``k * 64 + sy * 8 + sx`` weighs neighbour k (row-major 3x3) for sub-pixel (sy, sx);
    the softmax runs over the 9 neighbours. Flow must be multiplied by 8 by the caller (pixel units).
    """
    b, c, h, w = data.shape
    logits = mask.view(b, 1, 9, FACTOR, FACTOR, h, w)
    # softmax over the 9 neighbours, written out: ORT's Softmax kernel over a 9-long axis costs ~4x the
    # max/exp/sum over the leading axis of contiguous 8*8*h*w planes. Same formula as torch.softmax.
    e = torch.exp(logits - logits.amax(dim=2, keepdim=True))
    weights = e / e.sum(dim=2, keepdim=True)
    taps = neighbourhood3x3(data).view(b, c, 9, 1, 1, h, w)
    up = torch.sum(weights * taps, dim=2)  # (B, C, 8, 8, h, w): (sy, sx, y, x)
    return up.permute(0, 1, 4, 2, 5, 3).reshape(b, c, FACTOR * h, FACTOR * w)
