"""Flow encoder: deformable self-attention over the multi-scale flow-intrinsics tokens (post-norm)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from mvoformer.models.mvoformer.config import MVOFormerConfig
from mvoformer.models.mvoformer.ms_deform_attn import MSDeformAttn, Shapes
from mvoformer.models.sampling import Sampler


def encoder_reference_points(shapes: Shapes, batch: int, device: torch.device | None = None) -> Tensor:
    """Pixel centres ((j + 0.5) / w, (i + 0.5) / h) of every level, shared by all levels.

    Returns (B, S, L, 2): the official valid ratios are all 1 (no padding masks).
    """
    points = []
    for h, w in shapes:
        y = (torch.arange(h, dtype=torch.float32, device=device) + 0.5) / h
        x = (torch.arange(w, dtype=torch.float32, device=device) + 0.5) / w
        grid_y, grid_x = torch.meshgrid(y, x, indexing="ij")
        points.append(torch.stack((grid_x.reshape(-1), grid_y.reshape(-1)), -1))  # (h*w, 2)
    ref = torch.cat(points, 0)  # (S, 2)
    return ref[None, :, None, :].expand(batch, -1, len(shapes), -1)


class EncoderLayer(nn.Module):
    """src + MSDA(src + pos) -> norm1 -> + FFN (GELU) -> norm2; dropout 0.1 in training."""

    def __init__(self, config: MVOFormerConfig, sampler: Sampler) -> None:
        super().__init__()
        d = config.hidden_dim
        self.self_attn = MSDeformAttn(d, config.num_levels, config.num_heads, config.num_points, sampler)
        self.norm1 = nn.LayerNorm(d)
        self.linear1 = nn.Linear(d, config.encoder_ffn_dim)
        self.linear2 = nn.Linear(config.encoder_ffn_dim, d)
        self.norm2 = nn.LayerNorm(d)
        self.dropout = nn.Dropout(config.dropout)

    def forward(self, src: Tensor, pos: Tensor, reference_points: Tensor, shapes: Shapes) -> Tensor:
        src = self.norm1(src + self.dropout(self.self_attn(src + pos, reference_points, src, shapes)))
        ffn = self.linear2(self.dropout(F.gelu(self.linear1(src))))
        return self.norm2(src + self.dropout(ffn))


class Encoder(nn.Module):
    """forward: src, pos (B, S, C), shapes -> memory (B, S, C)."""

    def __init__(self, config: MVOFormerConfig, sampler: Sampler) -> None:
        super().__init__()
        self.layers = nn.ModuleList(EncoderLayer(config, sampler) for _ in range(config.encoder_layers))

    def forward(self, src: Tensor, pos: Tensor, shapes: Shapes) -> Tensor:
        reference_points = encoder_reference_points(shapes, src.shape[0], src.device)
        for layer in self.layers:
            src = layer(src, pos, reference_points, shapes)
        return src
