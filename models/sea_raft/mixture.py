"""Sea-RAFT's mixture-of-Laplace uncertainty from the raw ``info`` output (official ``RAFT.forward``, loss part).

``info`` channels are [weight logits (2), raw log b (2)], as returned by the network (unclamped, as the
official ``test_mode`` returns them). The large-b component's log b is clamped to [0, var_max], the
small-b one to [var_min, 0]; released configs use var_min 0, so the small component has b = 1 exactly.
"""

from __future__ import annotations

import torch
from torch import Tensor

from .config import SeaRAFTConfig


def laplace_mixture(info: Tensor, config: SeaRAFTConfig) -> tuple[Tensor, Tensor]:
    """info (B, 4, H, W) -> (weight logits (B, 2, H, W), log b (B, 2, H, W)) with the official clamps.

    With ``use_var`` false both log b are 0 (the official var_min = var_max = 0).
    """
    var_min, var_max = (config.var_min, config.var_max) if config.use_var else (0.0, 0.0)
    logits, raw = info[:, :2], info[:, 2:]
    log_b = torch.stack([raw[:, 0].clamp(0.0, var_max), raw[:, 1].clamp(var_min, 0.0)], dim=1)
    return logits, log_b
