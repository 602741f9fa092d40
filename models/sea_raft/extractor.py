"""The ResNet encoders of Sea-RAFT (official ``ResNetFPN``: a plain ResNet trunk to 1/8, no FPN).

Module names equal the released checkpoint's (``conv1``, ``bn1``, ``layer1.0.conv1``, ...,
``final_conv``). Where a block changes width or stride the checkpoint registers one BatchNorm twice,
as ``bn3`` and ``downsample.1``; this module registers it once, as ``downsample.1``, and
``checkpoint.remap_sea_raft`` folds the alias. BatchNorm follows the module's train/eval mode as the
official one does (the official training runs ``model.train()``; inference and export run in eval).
"""

from __future__ import annotations

from torch import Tensor, nn

from .config import SeaRAFTConfig


class BasicBlock(nn.Module):
    """Two conv3x3 (with bias) -> BN -> ReLU, plus a conv1x1 + BN shortcut where the shape changes."""

    def __init__(self, in_planes: int, planes: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_planes, planes, 3, stride=stride, padding=1)
        self.conv2 = nn.Conv2d(planes, planes, 3, padding=1)
        self.bn1 = nn.BatchNorm2d(planes)
        self.bn2 = nn.BatchNorm2d(planes)
        self.relu = nn.ReLU()
        self.downsample: nn.Module | None = None
        if stride != 1 or in_planes != planes:
            self.downsample = nn.Sequential(nn.Conv2d(in_planes, planes, 1, stride=stride), nn.BatchNorm2d(planes))

    def forward(self, x: Tensor) -> Tensor:
        y = self.relu(self.bn1(self.conv1(x)))
        y = self.relu(self.bn2(self.conv2(y)))
        shortcut = x if self.downsample is None else self.downsample(x)
        return self.relu(shortcut + y)


class ResNetEncoder(nn.Module):
    """Image(s) to features at 1/8 resolution.

    forward: x (B, input_dim, H, W) with H, W multiples of 8 -> (B, 2 * dim, H/8, W/8).
    """

    def __init__(self, config: SeaRAFTConfig, input_dim: int) -> None:
        super().__init__()
        c = config
        self.conv1 = nn.Conv2d(input_dim, c.initial_dim, 7, stride=2, padding=3)
        self.bn1 = nn.BatchNorm2d(c.initial_dim)
        self.relu = nn.ReLU()
        widths = (c.initial_dim, *c.block_dims)
        strides = (1, 2, 2)  # stem 1/2, then layer2 1/4, layer3 1/8
        self.layer1, self.layer2, self.layer3 = (
            self._layer(widths[i], widths[i + 1], strides[i], c.trunk_blocks[i]) for i in range(3)
        )
        self.final_conv = nn.Conv2d(c.block_dims[2], c.feature_dim, 1)

    @staticmethod
    def _layer(in_planes: int, planes: int, stride: int, blocks: int) -> nn.Sequential:
        first = BasicBlock(in_planes, planes, stride)
        return nn.Sequential(first, *(BasicBlock(planes, planes, 1) for _ in range(blocks - 1)))

    def forward(self, x: Tensor) -> Tensor:
        x = self.relu(self.bn1(self.conv1(x)))  # (B, initial_dim, H/2, W/2)
        x = self.layer3(self.layer2(self.layer1(x)))  # (B, block_dims[2], H/8, W/8)
        return self.final_conv(x)  # (B, 2 * dim, H/8, W/8)
