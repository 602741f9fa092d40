"""The building blocks of a DINOv3 ViT, named as in the released checkpoints (``dinov3/layers/*``).

A block is pre-norm: ``x + ls1(attn(norm1(x)))`` then ``x + ls2(mlp(norm2(x)))``. Module and parameter
names equal the official ones so that a released state dict loads without renaming.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .config import DINOv3Config, FFNKind
from .rope import apply_rope


def k_bias_mask(out_features: int) -> Tensor:
    """(3C,) ones with the K third zeroed: the released models train and run without a K bias."""
    mask = torch.ones(out_features)
    mask[out_features // 3: 2 * out_features // 3] = 0.0
    return mask


class MaskedBiasLinear(nn.Linear):
    """The qkv projection whose bias is multiplied by the ``bias_mask`` buffer (official LinearKMaskedBias)."""

    def __init__(self, in_features: int, out_features: int) -> None:
        super().__init__(in_features, out_features, bias=True)
        self.register_buffer("bias_mask", k_bias_mask(out_features))

    def forward(self, x: Tensor) -> Tensor:
        return F.linear(x, self.weight, self.bias * self.bias_mask.to(self.bias.dtype))


class PatchEmbed(nn.Module):
    """Non-overlapping patch x patch convolution: (B, 3, H, W) -> (B, C, H/p, W/p)."""

    def __init__(self, config: DINOv3Config) -> None:
        super().__init__()
        p = config.patch_size
        self.proj = nn.Conv2d(config.in_chans, config.embed_dim, kernel_size=p, stride=p)

    def forward(self, x: Tensor) -> Tensor:
        return self.proj(x)


class SelfAttention(nn.Module):
    """Multi-head self-attention with RoPE on the patch tokens (the last h*w of the sequence)."""

    def __init__(self, config: DINOv3Config) -> None:
        super().__init__()
        c = config.embed_dim
        self.num_heads = config.num_heads
        self.qkv = MaskedBiasLinear(c, 3 * c) if config.mask_k_bias else nn.Linear(c, 3 * c, bias=config.qkv_bias)
        self.proj = nn.Linear(c, c, bias=config.proj_bias)

    def forward(self, x: Tensor, rope: tuple[Tensor, Tensor]) -> Tensor:
        """x (B, N, C), rope = (sin, cos) each (h*w, head_dim) -> (B, N, C)."""
        n, c = x.shape[1], x.shape[2]
        qkv = self.qkv(x).reshape(-1, n, 3, self.num_heads, c // self.num_heads)  # (B, N, 3, heads, hd)
        q, k, v = qkv.permute(2, 0, 3, 1, 4).unbind(0)  # each (B, heads, N, hd)
        q, k = self._rotate(q, rope), self._rotate(k, rope)
        out = F.scaled_dot_product_attention(q, k, v)  # (B, heads, N, hd)
        return self.proj(out.transpose(1, 2).reshape(-1, n, c))  # (B, N, C)

    @staticmethod
    def _rotate(t: Tensor, rope: tuple[Tensor, Tensor]) -> Tensor:
        """RoPE on the patch tokens only, computed in the tables' dtype as officially, then cast back."""
        sin, cos = rope
        prefix = t.shape[-2] - sin.shape[-2]  # class + storage tokens
        rotated = apply_rope(t[:, :, prefix:].to(sin.dtype), sin, cos).to(t.dtype)
        return torch.cat((t[:, :, :prefix], rotated), dim=-2)


class Mlp(nn.Module):
    """ViT-S FFN: fc1 -> GELU (erf) -> fc2."""

    def __init__(self, config: DINOv3Config) -> None:
        super().__init__()
        c, hidden = config.embed_dim, config.ffn_hidden
        self.fc1 = nn.Linear(c, hidden, bias=config.ffn_bias)
        self.fc2 = nn.Linear(hidden, c, bias=config.ffn_bias)

    def forward(self, x: Tensor) -> Tensor:
        return self.fc2(F.gelu(self.fc1(x)))


class SwiGLU(nn.Module):
    """ViT-S+ FFN: w3(silu(w1 x) * w2 x)."""

    def __init__(self, config: DINOv3Config) -> None:
        super().__init__()
        c, hidden = config.embed_dim, config.ffn_hidden
        self.w1 = nn.Linear(c, hidden, bias=config.ffn_bias)
        self.w2 = nn.Linear(c, hidden, bias=config.ffn_bias)
        self.w3 = nn.Linear(hidden, c, bias=config.ffn_bias)

    def forward(self, x: Tensor) -> Tensor:
        return self.w3(F.silu(self.w1(x)) * self.w2(x))


class LayerScale(nn.Module):
    """Per-channel residual gain ``gamma``."""

    def __init__(self, dim: int, init: float) -> None:
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), init))

    def forward(self, x: Tensor) -> Tensor:
        return x * self.gamma


class Block(nn.Module):
    """Pre-norm transformer block with LayerScale on both residual branches."""

    def __init__(self, config: DINOv3Config) -> None:
        super().__init__()
        c, eps = config.embed_dim, config.norm_eps
        self.norm1 = nn.LayerNorm(c, eps=eps)
        self.attn = SelfAttention(config)
        self.ls1 = LayerScale(c, config.layerscale_init)
        self.norm2 = nn.LayerNorm(c, eps=eps)
        self.mlp = Mlp(config) if config.ffn is FFNKind.MLP else SwiGLU(config)
        self.ls2 = LayerScale(c, config.layerscale_init)

    def forward(self, x: Tensor, rope: tuple[Tensor, Tensor]) -> Tensor:
        """x (B, N, C) -> (B, N, C)."""
        x = x + self.ls1(self.attn(self.norm1(x), rope))
        return x + self.ls2(self.mlp(self.norm2(x)))
