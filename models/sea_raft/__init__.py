"""Sea-RAFT optical flow (princeton-vl/SEA-RAFT), variants S, M and L, written to compute the official numbers.

Build then load: ``load_sea_raft(path, variant)`` for released weights (``.pth`` or HF ``.safetensors``),
or ``SeaRAFT(SeaRAFTConfig.for_variant("S"))`` + ``load_state_dict(remap_sea_raft(sd))``.
``Sampler.GATHER`` makes the correlation lookup gather-only (no GridSample in exported graphs).
"""

from mvoformer.models.sampling import Sampler

from .checkpoint import CheckpointError, detect_variant, load_sea_raft, read_state_dict, remap_sea_raft, sea_raft_weights
from .config import SeaRAFTConfig, Variant, parse_variant, variant_label, variant_of
from .layout import model_layout, official_layout, parameter_count, random_official_state_dict
from .mixture import laplace_mixture
from .padding import pad_amounts, pad_to_multiple_of_8, unpad
from .raft import SeaRAFT

__all__ = [
    "CheckpointError",
    "Sampler",
    "SeaRAFT",
    "SeaRAFTConfig",
    "Variant",
    "detect_variant",
    "laplace_mixture",
    "load_sea_raft",
    "model_layout",
    "official_layout",
    "pad_amounts",
    "pad_to_multiple_of_8",
    "parameter_count",
    "parse_variant",
    "random_official_state_dict",
    "read_state_dict",
    "remap_sea_raft",
    "sea_raft_weights",
    "unpad",
    "variant_label",
    "variant_of",
]
