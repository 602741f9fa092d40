"""Pose decoder: learned queries refined by self-attention, flow cross-attention and DINO tokens.

Per layer (official `PoseDecoderLayer`): self-attention with QK RMS norm on tgt + pos -> norm2;
deformable cross-attention into the flow memory; in the full model the shared motion-semantic block
and an uncertainty-weighted attention to its tokens; tgt = norm_feature(tgt + flow + 0.8 * semantic);
FFN -> norm3. The official `norm1` is registered but never used, so it is not built here.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from mvoformer.models.mvoformer.attention import CrossAttention, FeedForward, SelfAttention
from mvoformer.models.mvoformer.config import MVOFormerConfig
from mvoformer.models.mvoformer.motion_semantic import MotionSemanticBlock
from mvoformer.models.mvoformer.ms_deform_attn import MSDeformAttn, Shapes
from mvoformer.models.sampling import Sampler


class DecoderLayer(nn.Module):
    def __init__(self, config: MVOFormerConfig, sampler: Sampler) -> None:
        super().__init__()
        d = config.hidden_dim
        self.config = config
        self.self_attn = SelfAttention(d, config.num_heads)
        self.norm2 = nn.LayerNorm(d)
        self.cross_attn = MSDeformAttn(d, config.num_levels, config.num_heads, config.num_points, sampler)
        if config.semantic:
            self.cross_attn_feature = CrossAttention(d, config.token_dim, config.num_heads)
        self.norm_feature = nn.LayerNorm(d)
        self.ffn = FeedForward(d, config.decoder_ffn_dim)
        self.norm3 = nn.LayerNorm(d)

    def forward(self, tgt: Tensor, query_pos: Tensor, reference_points: Tensor, memory: Tensor, shapes: Shapes,
                semantic: MotionSemanticBlock | None = None, tokens_prev: Tensor | None = None,
                tokens: Tensor | None = None) -> tuple[Tensor, Tensor | None]:
        """tgt, query_pos (B, Q, D); reference_points (B, Q, L, 2) -> tgt (B, Q, D), U (B, 1, h, w) | None."""
        tgt = self.norm2(tgt + self.self_attn(tgt + query_pos))
        flow = self.cross_attn(tgt + query_pos, reference_points, memory, shapes)
        if semantic is None:
            tgt, u = self.norm_feature(tgt + flow), None
        else:
            fused, u, weight = semantic(tgt, query_pos, tokens_prev, tokens)  # (B, h*w, C), U, W (B, h*w)
            bias = torch.log(weight + self.config.mask_log_eps)[:, None, None, :]  # (B, 1, 1, h*w)
            ms = self.cross_attn_feature(tgt + query_pos, fused, bias)
            tgt = self.norm_feature(tgt + flow + self.config.semantic_gamma * ms)
        return self.norm3(tgt + self.ffn(tgt)), u


class Decoder(nn.Module):
    """forward -> per-layer outputs [(B, Q, D)] and per-layer uncertainties [(B, 1, h, w)] (empty if flow-only).

    The same reference points (B, Q, 2) serve every layer and level (no box refinement, valid ratios 1).
    """

    def __init__(self, config: MVOFormerConfig, sampler: Sampler) -> None:
        super().__init__()
        self.num_levels = config.num_levels
        self.layers = nn.ModuleList(DecoderLayer(config, sampler) for _ in range(config.decoder_layers))
        self.motion_semantic = MotionSemanticBlock(config) if config.semantic else None

    def forward(self, tgt: Tensor, query_pos: Tensor, reference_points: Tensor, memory: Tensor, shapes: Shapes,
                tokens_prev: Tensor | None = None, tokens: Tensor | None = None) -> tuple[list[Tensor], list[Tensor]]:
        ref = reference_points[:, :, None, :].expand(-1, -1, self.num_levels, -1)  # (B, Q, L, 2)
        outputs, uncertainties = [], []
        for layer in self.layers:
            tgt, u = layer(tgt, query_pos, ref, memory, shapes, self.motion_semantic, tokens_prev, tokens)
            outputs.append(tgt)
            if u is not None:
                uncertainties.append(u)
        return outputs, uncertainties
