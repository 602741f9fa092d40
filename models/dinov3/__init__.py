"""DINOv3 ViT-S/16 and ViT-S+/16 backbones (facebookresearch/dinov3), frozen feature extractors.

Reading order: ``config`` (the two presets), ``rope`` and ``layers`` (the parts), ``vit`` (the model),
``tokens`` and ``resize`` (MVOFormer's input path), ``layout`` and ``checkpoint`` (weights).
"""

from .checkpoint import (CheckpointError, check_layout, describe, detect_variant, extract_dinov3, load_dinov3,
                         read_checkpoint, remap_dinov3)
from .config import PRESETS, VITS16, VITS16PLUS, CoordNorm, DINOv3Config, FFNKind, preset
from .layout import official_layout, random_state_dict
from .resize import resize_policy
from .rope import RopeEmbedding, apply_rope, patch_coords, rope_periods, rotate_half
from .tokens import IMAGENET_MEAN, IMAGENET_STD, SemanticTokens
from .vit import DINOv3ViT

__all__ = [
    "CheckpointError", "CoordNorm", "DINOv3Config", "DINOv3ViT", "FFNKind", "IMAGENET_MEAN", "IMAGENET_STD",
    "PRESETS", "RopeEmbedding", "SemanticTokens", "VITS16", "VITS16PLUS", "apply_rope", "check_layout",
    "describe", "detect_variant", "extract_dinov3", "load_dinov3", "official_layout", "patch_coords", "preset",
    "random_state_dict", "read_checkpoint", "remap_dinov3", "resize_policy", "rope_periods", "rotate_half",
]
