"""MVOFormer's semantic branch input path: RGB frames in [0, 255] -> DINOv3 patch tokens.

Follows ``Network/Model/dinov3_module.py`` and ``Tool/Utils/utils.py: tensor_reshape_gpu``: ``/255``, the
aspect-preserving resize of ``resize_policy`` (bilinear, align_corners=False, no antialias), ImageNet
mean/std (torchvision ``Normalize``: ``(x - mean) / std``), then the last block's normalised patch tokens.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .resize import TARGET, resize_policy
from .vit import DINOv3ViT

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class SemanticTokens(nn.Module):
    """image (B, 3, H, W) RGB float in [0, 255] -> tokens (B, C, h/16, w/16), (h, w) = resize_policy(H, W).

    480 x 640 -> (B, 384, 24, 32). Sizes are Python ints from the input's static shape, so an exported graph
    is valid at its traced size. Train mode reaches the backbone (its RoPE augmentation included), as in
    MVOFormer's training; call under ``torch.no_grad()`` for a frozen backbone. In train mode one
    augmentation is drawn per block for the whole batch, so batch previous and current frames together
    to match MVOFormer's first pair.
    """

    def __init__(self, backbone: DINOv3ViT, target: int = TARGET) -> None:
        super().__init__()
        self.backbone = backbone
        self.target = target
        # Non-persistent: the state dict stays the backbone's keys only.
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, image: Tensor) -> Tensor:
        size = resize_policy(int(image.shape[-2]), int(image.shape[-1]), self.target)
        x = image / 255.0
        x = F.interpolate(x, size=size, mode="bilinear", align_corners=False)  # (B, 3, h, w)
        x = (x - self.mean) / self.std
        return self.backbone.forward_features(x)  # (B, C, h/16, w/16)
