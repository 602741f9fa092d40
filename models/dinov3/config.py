"""DINOv3 ViT configuration: the two released small backbones and every width, in one frozen dataclass.

Facts from facebookresearch/dinov3 ``dinov3/hub/backbones.py`` (``dinov3_vits16``, ``dinov3_vits16plus``)
and ``models/vision_transformer.py``: both are patch 16, width 384, depth 12, 6 heads, 4 storage tokens,
qkv bias with the K third masked to zero, LayerScale (init 1e-5), ``layernormbf16`` = LayerNorm eps 1e-5,
RoPE base 100 with "separate" coordinate normalisation in float32 and a training-only coordinate
rescale of 2 (no shift, no jitter). ViT-S has a GELU MLP of ratio 4; ViT-S+ a SwiGLU FFN of ratio 6.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class FFNKind(str, Enum):
    MLP = "mlp"  # fc1 -> GELU -> fc2
    SWIGLU = "swiglu"  # w3(silu(w1 x) * w2 x)


class CoordNorm(str, Enum):
    """How RoPE divides patch-centre coordinates before mapping them to [-1, 1]."""

    SEPARATE = "separate"  # h by H, w by W
    MIN = "min"  # both by min(H, W)
    MAX = "max"  # both by max(H, W)


ROPE_DTYPES = ("float32", "float16", "bfloat16")


@dataclass(frozen=True)
class DINOv3Config:
    """Widths and depths of one DINOv3 ViT. Defaults are the released ViT-S/16.

    ffn_ratio: hidden width over embed_dim before the SwiGLU rule (see ``ffn_hidden``).
    swiglu_align: the SwiGLU hidden width is rounded up to a multiple of this (official default 8).
    mask_k_bias: the qkv Linear carries a ``bias_mask`` buffer that zeroes the K third of its bias.
    layerscale_init: initial LayerScale gamma (only used by ``init_weights``; checkpoints override it).
    rope_rescale / rope_shift / rope_jitter: training-mode coordinate augmentations (None = off).
    rope_dtype: dtype of the RoPE tables; q and k are rotated in it and cast back.
    """

    name: str = "vits16"
    patch_size: int = 16
    in_chans: int = 3
    embed_dim: int = 384
    depth: int = 12
    num_heads: int = 6
    ffn: FFNKind = FFNKind.MLP
    ffn_ratio: float = 4.0
    swiglu_align: int = 8
    n_storage_tokens: int = 4
    qkv_bias: bool = True
    mask_k_bias: bool = True
    proj_bias: bool = True
    ffn_bias: bool = True
    layerscale_init: float = 1e-5
    norm_eps: float = 1e-5
    rope_base: float = 100.0
    rope_normalize: CoordNorm = CoordNorm.SEPARATE
    rope_rescale: float | None = 2.0
    rope_shift: float | None = None
    rope_jitter: float | None = None
    rope_dtype: str = "float32"

    def __post_init__(self) -> None:
        object.__setattr__(self, "ffn", FFNKind(self.ffn))
        object.__setattr__(self, "rope_normalize", CoordNorm(self.rope_normalize))
        for field in ("patch_size", "in_chans", "embed_dim", "depth", "num_heads", "swiglu_align"):
            if getattr(self, field) < 1:
                raise ValueError(f"DINOv3Config.{field} must be >= 1, got {getattr(self, field)}")
        if self.n_storage_tokens < 0:
            raise ValueError(f"DINOv3Config.n_storage_tokens must be >= 0, got {self.n_storage_tokens}")
        # Axial RoPE splits each head into (h, w) halves of cos/sin pairs: head_dim must divide by 4.
        if self.embed_dim % (4 * self.num_heads):
            raise ValueError(f"DINOv3Config: embed_dim {self.embed_dim} must be a multiple of 4 * num_heads "
                             f"({4 * self.num_heads}) for axial RoPE")
        if self.ffn_ratio <= 0:
            raise ValueError(f"DINOv3Config.ffn_ratio must be > 0, got {self.ffn_ratio}")
        if self.rope_dtype not in ROPE_DTYPES:
            raise ValueError(f"DINOv3Config.rope_dtype must be one of {ROPE_DTYPES}, got {self.rope_dtype!r}")
        if self.mask_k_bias and not self.qkv_bias:
            raise ValueError("DINOv3Config: mask_k_bias needs qkv_bias=True")
        for field in ("rope_rescale", "rope_jitter"):
            value = getattr(self, field)
            if value is not None and value < 1:
                raise ValueError(f"DINOv3Config.{field} must be >= 1 (a log-uniform range [1/r, r]), got {value}")

    @property
    def head_dim(self) -> int:
        return self.embed_dim // self.num_heads

    @property
    def ffn_hidden(self) -> int:
        """Hidden width of the FFN, by the official rule.

        The block asks for ``int(embed_dim * ffn_ratio)``; the MLP uses it as is, SwiGLU takes two thirds of
        it (``int(h * 2 / 3)``) rounded up to ``swiglu_align``: ViT-S+ 384 * 6 = 2304 -> 1536.
        """
        hidden = int(self.embed_dim * self.ffn_ratio)
        if self.ffn is FFNKind.MLP:
            return hidden
        d = int(hidden * 2 / 3)
        return d + (-d % self.swiglu_align)

    @property
    def num_prefix_tokens(self) -> int:
        """Class token plus storage tokens, which precede the patch tokens and get no RoPE."""
        return 1 + self.n_storage_tokens


VITS16 = DINOv3Config()
VITS16PLUS = DINOv3Config(name="vits16plus", ffn=FFNKind.SWIGLU, ffn_ratio=6.0)
PRESETS: dict[str, DINOv3Config] = {VITS16.name: VITS16, VITS16PLUS.name: VITS16PLUS}


def preset(name: str) -> DINOv3Config:
    """The released configuration called ``name`` ("vits16" or "vits16plus")."""
    if name not in PRESETS:
        raise ValueError(f"unknown DINOv3 preset {name!r}; known: {', '.join(PRESETS)}")
    return PRESETS[name]
