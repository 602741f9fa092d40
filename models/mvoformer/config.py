"""The MVOFormer network's configuration: one frozen dataclass, official presets, every width settable.

The official values come from `Configs/MVOFormer.yaml` and the constants hard-coded in
`Network/Model/{model,fp_transformer,attention}.py` of github.com/Sun-Shun/MVOFormer. Small widths
let tests build a model that runs in milliseconds and let the project train a small model on a CPU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# Motion normalisation: the network predicts motion / POSE_STD (Configs/MVOFormer.yaml, dataset.pose_std).
POSE_STD = (0.13, 0.13, 0.13, 0.013, 0.013, 0.013)


@dataclass(frozen=True)
class MVOFormerConfig:
    """Shapes and constants of `PoseNetwork`.

    semantic: True builds the motion-semantic branch (DINO tokens in, uncertainty out, the released
    `MVOFormer.pth`); False is the flow-only stage-1 model (`stage_1_model.pth`).
    """

    semantic: bool = True
    # Flow-intrinsics encoder: a 4-channel ResNet with bottleneck blocks (ResNet-50 = 64, (3, 4, 6, 3)).
    resnet_width: int = 64
    resnet_depths: tuple[int, ...] = (3, 4, 6, 3)
    input_downsample: int = 4  # cat(flow, intrinsics) is resized by 1/4 before the ResNet
    # "frozen": the official FrozenBatchNorm2d (buffers); "batch": trainable BatchNorm2d, for trunks
    # trained from scratch (the bundled default model). Official checkpoints need "frozen".
    resnet_norm: str = "frozen"
    # Official training freezes conv1 and layer1 (requires_grad False); their batch norms are buffers.
    freeze_stem: bool = True
    # Transformer.
    hidden_dim: int = 256
    norm_groups: int = 32  # GroupNorm groups in input_proj
    num_heads: int = 8
    num_levels: int = 4  # ResNet layer2..4 plus (num_levels - 3) stride-2 convolutions
    num_points: int = 4  # sampling points per head and level, encoder and decoder
    encoder_layers: int = 3
    decoder_layers: int = 3
    num_queries: int = 100
    encoder_ffn_dim: int = 1024
    decoder_ffn_dim: int = 1024  # official FeedForwardNet(d_model): 4 x hidden, not dim_feedforward
    dropout: float = 0.1  # encoder only; the decoder has none
    position_temperature: float = 10000.0
    # Motion-semantic block (one instance shared by all decoder layers).
    token_dim: int = 384  # DINOv3 ViT-S/16 and ViT-S+/16 embedding width
    token_ffn_dim: int = 1536
    semantic_gamma: float = 0.8  # tgt + tgt_flow + 0.8 * ms_out
    uncertainty_dropout: float = 0.5  # Dropout2d before the uncertainty head
    uncertainty_min: float = 0.1  # U = clamp(softplus(.), min=0.1)
    mask_clamp_max: float = 3.0  # W_mask = clamp_max(1 / (2 U^2), 3)
    mask_log_eps: float = 1e-6  # attention bias log(W_mask + 1e-6)
    # Pose heads: Conv1d(hidden -> hidden / 2) over the queries, then two MLPs of these widths.
    head_dims: tuple[int, int] = (128, 32)
    pose_std: tuple[float, ...] = POSE_STD

    def __post_init__(self) -> None:
        problems = []
        if self.resnet_norm not in ("frozen", "batch"):
            problems.append(f"resnet_norm must be 'frozen' or 'batch', got '{self.resnet_norm}'")
        if len(self.resnet_depths) != 4 or min(self.resnet_depths) < 1:
            problems.append(f"resnet_depths must be 4 positive block counts, got {self.resnet_depths}")
        if self.num_levels < 3:
            problems.append(f"num_levels must be >= 3 (ResNet layer2..4), got {self.num_levels}")
        if self.hidden_dim % self.num_heads or self.token_dim % self.num_heads:
            problems.append(f"hidden_dim {self.hidden_dim} and token_dim {self.token_dim} must divide by num_heads {self.num_heads}")
        if self.hidden_dim % self.norm_groups:
            problems.append(f"hidden_dim {self.hidden_dim} must divide by norm_groups {self.norm_groups}")
        if self.hidden_dim % 2:
            problems.append(f"hidden_dim must be even (query_embed splits into pos and tgt), got {self.hidden_dim}")
        if len(self.pose_std) != 6:
            problems.append(f"pose_std must have 6 values, got {len(self.pose_std)}")
        if problems:
            raise ValueError("invalid MVOFormerConfig: " + "; ".join(problems))

    @classmethod
    def full(cls) -> MVOFormerConfig:
        """The released MVOFormer (with the DINOv3 semantic branch)."""
        return cls(semantic=True)

    @classmethod
    def flow_only(cls) -> MVOFormerConfig:
        """Stage 1: flow and intrinsics only."""
        return cls(semantic=False)

    @classmethod
    def tiny(cls, semantic: bool = True) -> MVOFormerConfig:
        """A ~0.1 M-parameter model for tests: every code path, milliseconds per forward."""
        return cls(semantic=semantic, resnet_width=4, resnet_depths=(1, 1, 1, 1), hidden_dim=32,
                   norm_groups=8, num_heads=4, num_points=2, encoder_layers=1, decoder_layers=2,
                   num_queries=8, encoder_ffn_dim=64, decoder_ffn_dim=64, token_dim=16, token_ffn_dim=32,
                   head_dims=(16, 8))

    # Derived sizes.
    @property
    def resnet_channels(self) -> tuple[int, int, int]:
        """Output channels of layer2, layer3, layer4 (bottleneck expansion 4)."""
        return (self.resnet_width * 8, self.resnet_width * 16, self.resnet_width * 32)

    @property
    def head_dim(self) -> int:
        return self.hidden_dim // self.num_heads

    @property
    def uncertainty_bias(self) -> float:
        """ln(e - 1): softplus of a zero logit gives U = 1."""
        return math.log(math.exp(1) - 1)
