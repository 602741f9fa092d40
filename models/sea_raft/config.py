"""Sea-RAFT configuration: the released variants S, M and L and every width, in one frozen dataclass.

Facts from princeton-vl/SEA-RAFT ``config/eval/*.json`` and ``config/train/*.json``: S has a
ResNet-18-style trunk (``"pretrain": "resnet18"``, BasicBlocks [2, 2, 2]), M and L a ResNet-34-style one
([3, 4, 6]); L is M's weights run for 12 iterations instead of 4. Everything else is shared.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class Variant(str, Enum):
    S = "S"
    M = "M"
    L = "L"


TRUNK_BLOCKS: dict[Variant, tuple[int, int, int]] = {
    Variant.S: (2, 2, 2),
    Variant.M: (3, 4, 6),
    Variant.L: (3, 4, 6),
}
ITERATIONS: dict[Variant, int] = {Variant.S: 4, Variant.M: 4, Variant.L: 12}


def parse_variant(value: Variant | str) -> Variant:
    """S, M or L (any case) as a Variant; ValueError naming the value otherwise."""
    try:
        return Variant(str(getattr(value, "value", value)).upper())
    except ValueError:
        raise ValueError(f"unknown Sea-RAFT variant {value!r}: expected one of S, M, L") from None


@dataclass(frozen=True)
class SeaRAFTConfig:
    """Widths and depths of one Sea-RAFT network. Defaults are the released S.

    trunk_blocks: BasicBlocks in layer1..layer3 of both encoders (fnet and cnet).
    initial_dim: channels of the stem (conv 7x7 stride 2). block_dims: channels of layer1..layer3.
    dim: hidden state and context width; the encoders output ``2 * dim`` (= 256 released).
    radius: correlation lookup radius (a (2r+1)^2 window per level). corr_levels: pyramid levels.
    iterations: refinement steps. num_blocks: ConvNeXt blocks in the update block.
    use_var, var_min, var_max: the mixture-of-Laplace clamp of log b (training loss only).
    """

    trunk_blocks: tuple[int, int, int] = TRUNK_BLOCKS[Variant.S]
    initial_dim: int = 64
    block_dims: tuple[int, int, int] = (64, 128, 256)
    dim: int = 128
    radius: int = 4
    corr_levels: int = 4
    iterations: int = ITERATIONS[Variant.S]
    num_blocks: int = 2
    use_var: bool = True
    var_min: float = 0.0
    var_max: float = 10.0

    def __post_init__(self) -> None:
        if len(self.trunk_blocks) != 3 or min(self.trunk_blocks) < 1:
            raise ValueError(f"trunk_blocks must be three counts >= 1, got {self.trunk_blocks}")
        if len(self.block_dims) != 3 or min(self.block_dims) < 1:
            raise ValueError(f"block_dims must be three widths >= 1, got {self.block_dims}")
        # The motion encoder splits dim into dim // 2 halves and keeps 2 channels for the flow itself.
        if self.dim < 4 or self.dim % 2:
            raise ValueError(f"dim must be even and >= 4, got {self.dim}")
        for name in ("initial_dim", "radius", "corr_levels", "num_blocks"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.iterations < 0:
            raise ValueError(f"iterations must be >= 0, got {self.iterations}")

    @classmethod
    def for_variant(cls, variant: Variant | str, **overrides) -> SeaRAFTConfig:
        """The released configuration of ``variant`` (S, M or L), with optional field overrides."""
        v = parse_variant(variant)
        fields = {"trunk_blocks": TRUNK_BLOCKS[v], "iterations": ITERATIONS[v]}
        fields.update(overrides)
        return cls(**fields)

    @property
    def feature_dim(self) -> int:
        """Channels of fnet's and cnet's output (256 released)."""
        return 2 * self.dim

    @property
    def window(self) -> int:
        """Side of the lookup window, 2r + 1."""
        return 2 * self.radius + 1

    @property
    def corr_channels(self) -> int:
        """Channels of the correlation lookup: levels * (2r + 1)^2 (324 released)."""
        return self.corr_levels * self.window**2


CUSTOM = "custom"  # the variant label of a configuration that is no released one


def variant_of(config: SeaRAFTConfig) -> Variant | None:
    """The released variant whose configuration ``config`` is exactly, or None (other widths)."""
    return next((v for v in Variant if config == SeaRAFTConfig.for_variant(v)), None)


def variant_label(config: SeaRAFTConfig) -> str:
    """"S", "M", "L", or "custom" for other widths: how manifests and messages name a configuration."""
    variant = variant_of(config)
    return CUSTOM if variant is None else variant.value
