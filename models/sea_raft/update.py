"""The update block: motion encoder and ConvNeXt refinement (official ``core/update.py``, ``core/layer.py``)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .config import SeaRAFTConfig


class MotionEncoder(nn.Module):
    """Correlation and current flow to motion features.

    forward: flow (B, 2, h, w), corr (B, corr_channels, h, w) -> (B, dim, h, w); its last two
    channels are the flow itself.
    """

    def __init__(self, config: SeaRAFTConfig) -> None:
        super().__init__()
        d = config.dim
        self.convc1 = nn.Conv2d(config.corr_channels, 2 * d, 1)
        self.convc2 = nn.Conv2d(2 * d, d + d // 2, 3, padding=1)
        self.convf1 = nn.Conv2d(2, d, 7, padding=3)
        self.convf2 = nn.Conv2d(d, d // 2, 3, padding=1)
        self.conv = nn.Conv2d(2 * d, d - 2, 3, padding=1)

    def forward(self, flow: Tensor, corr: Tensor) -> Tensor:
        cor = F.relu(self.convc2(F.relu(self.convc1(corr))))  # (B, 3d/2, h, w)
        flo = F.relu(self.convf2(F.relu(self.convf1(flow))))  # (B, d/2, h, w)
        out = F.relu(self.conv(torch.cat([cor, flo], dim=1)))  # (B, d - 2, h, w)
        return torch.cat([out, flow], dim=1)


class ConvNextBlock(nn.Module):
    """dwconv 7x7 -> LayerNorm -> Linear x4 -> GELU -> Linear -> gamma, residual, then conv1x1 to out_dim.

    forward: (B, dim, h, w) -> (B, out_dim, h, w). LayerNorm eps 1e-6 over channels (channels-last).
    """

    def __init__(self, dim: int, out_dim: int) -> None:
        super().__init__()
        self.dwconv = nn.Conv2d(dim, dim, 7, padding=3, groups=dim)
        self.norm = nn.LayerNorm(dim, eps=1e-6)
        self.pwconv1 = nn.Linear(dim, 4 * out_dim)
        self.act = nn.GELU()
        self.pwconv2 = nn.Linear(4 * out_dim, dim)
        # Layer scale, initialised as in the official code (1e-6) for training from scratch.
        self.gamma = nn.Parameter(torch.full((dim,), 1e-6))
        self.final = nn.Conv2d(dim, out_dim, 1)

    def forward(self, x: Tensor) -> Tensor:
        y = self.dwconv(x).permute(0, 2, 3, 1)  # (B, h, w, dim)
        y = self.pwconv2(self.act(self.pwconv1(self.norm(y))))
        y = (self.gamma * y).permute(0, 3, 1, 2)  # (B, dim, h, w)
        return self.final(x + y)


class UpdateBlock(nn.Module):
    """One refinement of the hidden state.

    forward: net (B, dim, h, w), context (B, dim, h, w), corr (B, corr_channels, h, w), flow (B, 2, h, w)
    -> new net (B, dim, h, w).
    """

    def __init__(self, config: SeaRAFTConfig) -> None:
        super().__init__()
        d = config.dim
        self.encoder = MotionEncoder(config)
        self.refine = nn.ModuleList(ConvNextBlock(3 * d, d) for _ in range(config.num_blocks))

    def forward(self, net: Tensor, context: Tensor, corr: Tensor, flow: Tensor) -> Tensor:
        inp = torch.cat([context, self.encoder(flow, corr)], dim=1)  # (B, 2d, h, w)
        for block in self.refine:
            net = block(torch.cat([net, inp], dim=1))  # (B, 3d, h, w) -> (B, d, h, w)
        return net
