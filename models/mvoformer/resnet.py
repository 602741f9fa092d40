"""The 4-channel ResNet of the flow-intrinsics encoder (ResNet-50 at the official widths).

torchvision's module names (`conv1`, `bn1`, `layer1..4.{i}.{conv1..3,bn1..3,downsample.0/1}`) so the
official `backbone.0.body.*` tensors load by a prefix change; written here because torchvision is not a
dependency. Batch norms are frozen (the official `FrozenBatchNorm2d`: four buffers, no running update),
which suits the official ImageNet-initialised trunk. A trunk trained from scratch has identity statistics
there and no normalisation at all (first-step gradient norms near 1e6), so ``norm="batch"`` gives it
ordinary trainable BatchNorm2d; in eval mode both compute the same affine map, and both export as one.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


class FrozenBatchNorm2d(nn.Module):
    """Batch norm with fixed statistics and affine terms, all buffers (never trained).

    Same arithmetic as the official one: ``x * (w * rsqrt(var + eps)) + (b - mean * scale)``.
    """

    def __init__(self, channels: int, eps: float = 1e-5) -> None:
        super().__init__()
        self.eps = eps
        self.register_buffer("weight", torch.ones(channels))
        self.register_buffer("bias", torch.zeros(channels))
        self.register_buffer("running_mean", torch.zeros(channels))
        self.register_buffer("running_var", torch.ones(channels))

    def forward(self, x: Tensor) -> Tensor:
        scale = self.weight.reshape(1, -1, 1, 1) * (self.running_var.reshape(1, -1, 1, 1) + self.eps).rsqrt()
        shift = self.bias.reshape(1, -1, 1, 1) - self.running_mean.reshape(1, -1, 1, 1) * scale
        return x * scale + shift


NORMS = {"frozen": FrozenBatchNorm2d, "batch": nn.BatchNorm2d}


def norm_layer(kind: str, channels: int) -> nn.Module:
    if kind not in NORMS:
        raise ValueError(f"resnet norm must be one of {sorted(NORMS)}, got '{kind}'")
    return NORMS[kind](channels)


class Bottleneck(nn.Module):
    """1x1 -> 3x3 (stride here, "ResNet v1.5") -> 1x1 x4, residual, ReLU."""

    expansion = 4

    def __init__(self, in_channels: int, width: int, stride: int, norm: str = "frozen") -> None:
        super().__init__()
        out_channels = width * self.expansion
        self.conv1 = nn.Conv2d(in_channels, width, 1, bias=False)
        self.bn1 = norm_layer(norm, width)
        self.conv2 = nn.Conv2d(width, width, 3, stride=stride, padding=1, bias=False)
        self.bn2 = norm_layer(norm, width)
        self.conv3 = nn.Conv2d(width, out_channels, 1, bias=False)
        self.bn3 = norm_layer(norm, out_channels)
        self.downsample = None
        if stride != 1 or in_channels != out_channels:
            self.downsample = nn.Sequential(nn.Conv2d(in_channels, out_channels, 1, stride=stride, bias=False),
                                            norm_layer(norm, out_channels))

    def forward(self, x: Tensor) -> Tensor:
        out = torch.relu(self.bn1(self.conv1(x)))
        out = torch.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        identity = x if self.downsample is None else self.downsample(x)
        return torch.relu(out + identity)


class ResNet(nn.Module):
    """Stem (7x7 s2 conv, BN, ReLU, 3x3 s2 max-pool) and four stages; returns stages 2-4.

    forward: x (B, in_channels, H, W) -> [(B, 8w, H/8, W/8), (B, 16w, H/16, W/16), (B, 32w, H/32, W/32)]
    with w = base width (64 for ResNet-50: 512, 1024, 2048 channels).
    """

    def __init__(self, in_channels: int = 4, width: int = 64, depths: tuple[int, ...] = (3, 4, 6, 3),
                 norm: str = "frozen") -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, width, 7, stride=2, padding=3, bias=False)
        self.bn1 = norm_layer(norm, width)
        self.maxpool = nn.MaxPool2d(3, stride=2, padding=1)
        channels = width
        stages = []
        for index, blocks in enumerate(depths):
            stage_width = width * 2**index
            stride = 1 if index == 0 else 2
            layers = [Bottleneck(channels, stage_width, stride, norm)]
            channels = stage_width * Bottleneck.expansion
            layers += [Bottleneck(channels, stage_width, 1, norm) for _ in range(blocks - 1)]
            stages.append(nn.Sequential(*layers))
        self.layer1, self.layer2, self.layer3, self.layer4 = stages

    def freeze_stem(self) -> None:
        """Stop gradients into conv1 and layer1, as the official training does."""
        for module in (self.conv1, self.layer1):
            module.requires_grad_(False)

    def forward(self, x: Tensor) -> list[Tensor]:
        x = self.maxpool(torch.relu(self.bn1(self.conv1(x))))
        c2 = self.layer1(x)
        c3 = self.layer2(c2)
        c4 = self.layer3(c3)
        c5 = self.layer4(c4)
        return [c3, c4, c5]
