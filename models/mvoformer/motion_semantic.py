"""The motion-semantic block (official `UncertaintyModule`): DINO tokens meet the pose queries.

One instance is shared by every decoder layer (the official decoder registers the same module six
times). Per call: align the previous and current tokens with a bottleneck, let every token attend to
the pose queries, and predict a per-token uncertainty U whose weight W = min(1 / (2 U^2), 3) biases the
decoder's attention to the tokens.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from mvoformer.models.mvoformer.attention import CrossAttention, FeedForward
from mvoformer.models.mvoformer.config import MVOFormerConfig


class TemporalBottleneck(nn.Module):
    """cat(prev, cur) (B, 2C, h, w) -> (B, C, h, w): 1x1 -> 3x3 -> 1x1 with a projected shortcut.

    Trainable batch norms (running statistics update in training, as in the official model).
    """

    def __init__(self, channels: int) -> None:
        super().__init__()
        c = channels
        self.conv1 = nn.Conv2d(2 * c, c, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(c)
        self.conv2 = nn.Conv2d(c, c, 3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(c)
        self.conv3 = nn.Conv2d(c, c, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(c)
        self.downsample = nn.Sequential(nn.Conv2d(2 * c, c, 1, bias=False), nn.BatchNorm2d(c))

    def forward(self, x: Tensor) -> Tensor:
        out = torch.relu(self.bn1(self.conv1(x)))
        out = torch.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        return torch.relu(out + self.downsample(x))


class MotionSemanticBlock(nn.Module):
    """forward(tgt, query_pos (B, Q, D), tokens_prev, tokens (B, C, h, w)) ->
    (fused tokens (B, h*w, C), uncertainty U (B, 1, h, w), attention weight W (B, h*w)).
    """

    def __init__(self, config: MVOFormerConfig) -> None:
        super().__init__()
        c = config.token_dim
        self.config = config
        self.temporal = TemporalBottleneck(c)
        self.cross_attn_uncert = CrossAttention(c, config.hidden_dim, config.num_heads)
        self.norm_uncert = nn.LayerNorm(c)
        self.ffn = FeedForward(c, config.token_ffn_dim)
        self.norm_ffn = nn.LayerNorm(c)
        self.uncertainty_dropout = nn.Dropout2d(config.uncertainty_dropout)
        self.bn = nn.BatchNorm2d(c)
        self.mask = nn.Conv2d(c, 1, 1)

    def uncertainty(self, tokens: Tensor) -> Tensor:
        """(B, C, h, w) -> U (B, 1, h, w) >= uncertainty_min; a zero logit gives U = 1."""
        logits = self.mask(self.bn(self.uncertainty_dropout(tokens))) + self.config.uncertainty_bias
        return F.softplus(logits).clamp(min=self.config.uncertainty_min)

    def forward(self, tgt: Tensor, query_pos: Tensor, tokens_prev: Tensor, tokens: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        b, c, h, w = tokens.shape
        # Order matters: the bottleneck's input channels are [previous frame, current frame].
        aligned = self.temporal(torch.cat([tokens_prev, tokens], dim=1))  # (B, C, h, w)
        x = aligned.reshape(b, c, h * w).permute(0, 2, 1)  # (B, h*w, C)
        x = self.norm_uncert(x + self.cross_attn_uncert(x, tgt + query_pos))
        x = self.norm_ffn(x + self.ffn(x))
        u = self.uncertainty(x.permute(0, 2, 1).reshape(b, c, h, w))  # (B, 1, h, w)
        weight = (1 / (2 * u.pow(2))).reshape(b, h * w).clamp_max(self.config.mask_clamp_max)
        return x, u, weight
