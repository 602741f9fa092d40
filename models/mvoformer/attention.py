"""Dense multi-head attention of the pose decoder: self-attention with QK RMS norm, cross-attention.

Written as explicit matmul / softmax (not SDPA) so the exported graph is plain MatMul and Softmax and
the weighted variant, which adds a per-key logit bias, shares the same code.
Names (`to_qkv`, `to_q`, `to_kv`, `to_out`, `q_rms_norm.gamma`) are the official checkpoint's.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def attend(q: Tensor, k: Tensor, v: Tensor, logit_bias: Tensor | None = None) -> Tensor:
    """softmax(q k^T / sqrt(d) + bias) v per head.

    q (B, Lq, H, d), k and v (B, Lk, H, d), logit_bias broadcastable to (B, H, Lq, Lk).
    Returns (B, Lq, H * d), channel = head * d + i.
    """
    b, lq, heads, d = q.shape
    q, k, v = q.transpose(1, 2), k.transpose(1, 2), v.transpose(1, 2)  # (B, H, L, d)
    logits = q @ k.transpose(-2, -1) / math.sqrt(d)  # (B, H, Lq, Lk)
    if logit_bias is not None:
        logits = logits + logit_bias
    out = torch.softmax(logits, dim=-1) @ v  # (B, H, Lq, d)
    return out.transpose(1, 2).reshape(b, lq, heads * d)


class MultiHeadRMSNorm(nn.Module):
    """x / ||x|| * gamma * sqrt(d) per head: x (..., H, d), gamma (H, d)."""

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.scale = dim**0.5
        self.gamma = nn.Parameter(torch.ones(heads, dim))

    def forward(self, x: Tensor) -> Tensor:
        return (F.normalize(x.float(), dim=-1) * self.gamma * self.scale).to(x.dtype)


class SelfAttention(nn.Module):
    """Multi-head self-attention with RMS-normalised queries and keys: x (B, L, C) -> (B, L, C)."""

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.to_qkv = nn.Linear(dim, dim * 3)
        self.q_rms_norm = MultiHeadRMSNorm(dim // heads, heads)
        self.k_rms_norm = MultiHeadRMSNorm(dim // heads, heads)
        self.to_out = nn.Linear(dim, dim)

    def forward(self, x: Tensor) -> Tensor:
        b, n, _ = x.shape
        q, k, v = self.to_qkv(x).view(b, n, 3, self.heads, -1).unbind(2)  # each (B, L, H, d)
        return self.to_out(attend(self.q_rms_norm(q), self.k_rms_norm(k), v))


class CrossAttention(nn.Module):
    """Queries x (B, Lq, C) attend to context (B, Lk, C_ctx) -> (B, Lq, C); optional per-key logit bias."""

    def __init__(self, dim: int, context_dim: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.to_q = nn.Linear(dim, dim)
        self.to_kv = nn.Linear(context_dim, dim * 2)
        self.to_out = nn.Linear(dim, dim)

    def forward(self, x: Tensor, context: Tensor, logit_bias: Tensor | None = None) -> Tensor:
        b, n, _ = x.shape
        q = self.to_q(x).view(b, n, self.heads, -1)  # (B, Lq, H, d)
        k, v = self.to_kv(context).view(b, context.shape[1], 2, self.heads, -1).unbind(2)  # (B, Lk, H, d)
        return self.to_out(attend(q, k, v, logit_bias))


class FeedForward(nn.Module):
    """Linear -> GELU (tanh approximation) -> Linear; `mlp.0` / `mlp.2` as in the checkpoint."""

    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(approximate="tanh"), nn.Linear(hidden, dim))

    def forward(self, x: Tensor) -> Tensor:
        return self.mlp(x)
