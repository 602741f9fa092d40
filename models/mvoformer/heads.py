"""Pose heads (official `Conv_Head`): one per decoder layer, summed cumulatively over layers.

Each head: Conv1d(D -> D/2, k3, p1) across the query axis, flatten channel-major (c * Q + q), then a
translation and a rotation MLP: Linear(D/2 * Q, 128) (no activation) -> Linear(128, 32) -> GELU ->
Linear(32, 3), the last zero-initialised. Layer i predicts sum_{j <= i} head_j(hs_j) in [t, rotvec]
space. The official model builds one more clone than it uses; it is not built here.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from mvoformer.models.mvoformer.config import MVOFormerConfig


def _mlp(in_dim: int, hidden: tuple[int, int]) -> nn.Sequential:
    out = nn.Linear(hidden[1], 3)
    nn.init.zeros_(out.weight)
    nn.init.zeros_(out.bias)
    return nn.Sequential(nn.Linear(in_dim, hidden[0]), nn.Linear(hidden[0], hidden[1]), nn.GELU(), out)


class PoseHead(nn.Module):
    """hs (B, Q, D) -> translation (B, 3), rotation (B, 3) increments."""

    def __init__(self, config: MVOFormerConfig) -> None:
        super().__init__()
        half = config.hidden_dim // 2
        self.conv = nn.Conv1d(config.hidden_dim, half, kernel_size=3, padding=1)
        self.translation = _mlp(half * config.num_queries, config.head_dims)
        self.rotation = _mlp(half * config.num_queries, config.head_dims)

    def forward(self, hs: Tensor) -> tuple[Tensor, Tensor]:
        x = self.conv(hs.permute(0, 2, 1)).flatten(1)  # (B, D/2 * Q), channel-major
        return self.translation(x), self.rotation(x)


class PoseHeads(nn.Module):
    """[hs_i (B, Q, D)] -> translations, rotations (L, B, 3): cumulative sums of the heads' outputs."""

    def __init__(self, config: MVOFormerConfig) -> None:
        super().__init__()
        self.heads = nn.ModuleList(PoseHead(config) for _ in range(config.decoder_layers))

    def forward(self, outputs: list[Tensor]) -> tuple[Tensor, Tensor]:
        translations, rotations = [], []
        for i, (head, hs) in enumerate(zip(self.heads, outputs)):
            t, r = head(hs)
            if i > 0:
                t, r = translations[-1] + t, rotations[-1] + r
            translations.append(t)
            rotations.append(r)
        return torch.stack(translations), torch.stack(rotations)
