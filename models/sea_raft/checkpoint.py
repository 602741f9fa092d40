"""Loading Sea-RAFT weights: the ``.pth`` of the SEA-RAFT release, HF ``model.safetensors``, and this
project's ``{'config', 'state_dict'}`` files of other widths (``models.checkpoint_format``).

``remap_sea_raft`` is pure (state dict in, state dict out) and strict: it folds the ``bn3`` /
``downsample.1`` BatchNorm alias, strips a DDP ``module.`` prefix and names every missing, unexpected
or mis-shaped key. ``sea_raft_weights`` is the one path from a loaded file to (configuration, state
dict): the config entry, or S vs M detected from the trunk depths, checked against an asked variant.
``load_sea_raft`` reads a file and builds the model on it; the exporter reads its own file (for the
hash) and takes the same path. Nothing is downloaded.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import torch
from torch import Tensor

from mvoformer.models import checkpoint_format as fmt
from mvoformer.models.checkpoint_error import CheckpointError, WeightsFileError
from mvoformer.models.sampling import Sampler
from mvoformer.models.state_dict import diff_state_dict
from mvoformer.models.weights_file import WRAPPERS, describe_weights, load_weights_file, strip_module_prefix

from .config import TRUNK_BLOCKS, SeaRAFTConfig, Variant, parse_variant, variant_label, variant_of
from .layout import alias_pairs, model_layout, official_layout
from .raft import SeaRAFT

MARKERS = ("fnet.conv1.weight", "cnet.conv1.weight", "update_block.encoder.convc1.weight")


def describe(obj: object) -> str:
    """What a loaded object that is not a Sea-RAFT state dict looks like, for error messages."""
    return describe_weights(obj, "a Sea-RAFT network")


def is_sea_raft(state_dict: Mapping[str, object]) -> bool:
    """Whether a (prefix-stripped) mapping holds Sea-RAFT's marker keys."""
    return all(k in state_dict for k in MARKERS)


def trunk_depths(state_dict: Mapping[str, object]) -> tuple[int, int, int]:
    """BasicBlocks per layer of fnet, read from ``fnet.layer{j}.{i}.conv1.weight`` keys."""
    depths = []
    for j in (1, 2, 3):
        head = f"fnet.layer{j}."
        blocks = {k[len(head) :].split(".", 1)[0] for k in state_dict if k.startswith(head) and k.endswith(".conv1.weight")}
        depths.append(len(blocks))
    return tuple(depths)


def unwrap_state_dict(obj: object) -> dict[str, object] | None:
    """The Sea-RAFT state dict in a loaded object, ``module.`` stripped: the object itself or the state dict
    of a training-checkpoint dict (``model_state`` / ``state_dict``); None if neither holds Sea-RAFT keys."""
    if not isinstance(obj, Mapping):
        return None
    inner = next((obj[k] for k in WRAPPERS if isinstance(obj.get(k), Mapping)), {})
    for candidate in (obj, inner):
        state = strip_module_prefix(candidate)
        if is_sea_raft(state):
            return state
    return None


def detect_variant(state_dict: Mapping[str, object]) -> Variant:
    """S or M from the trunk depths (L has M's weights, so it is never detected)."""
    depths = trunk_depths(strip_module_prefix(state_dict))
    for variant in (Variant.S, Variant.M):
        if depths == TRUNK_BLOCKS[variant]:
            return variant
    raise CheckpointError(
        f"Sea-RAFT trunk depths {depths} match no released variant (S {TRUNK_BLOCKS[Variant.S]}, M {TRUNK_BLOCKS[Variant.M]})"
    )


def remap_sea_raft(state_dict: Mapping[str, object], config: SeaRAFTConfig | None = None) -> dict[str, Tensor]:
    """A released Sea-RAFT state dict -> ``SeaRAFT(config).state_dict()`` layout, checked strictly.

    Accepts both BatchNorm aliases of a shape-changing block (``bn3.*`` and ``downsample.1.*``, the
    ``.pth`` layout; they must hold equal tensors) or either one alone (HF ``model.safetensors``).
    ``config`` defaults to the released config of the detected variant. Raises CheckpointError naming
    the keys on anything missing, unexpected, mis-shaped or of the wrong dtype.
    """
    sd = strip_module_prefix(state_dict)
    if not is_sea_raft(sd):
        raise CheckpointError(f"not a Sea-RAFT state dict: it looks like {describe(sd)}")
    config = config if config is not None else SeaRAFTConfig.for_variant(detect_variant(sd))
    expected = model_layout(config)
    pairs = alias_pairs(official_layout(config))  # bn3 key -> downsample.1 key
    out: dict[str, Tensor] = {}
    for key, value in sd.items():
        if not isinstance(value, Tensor):
            raise CheckpointError(f"Sea-RAFT key {key} holds a {type(value).__name__}, not a tensor")
        target = pairs.get(key)
        if target is not None and target in sd:
            other = sd[target]
            if not isinstance(other, Tensor) or other.shape != value.shape or not torch.equal(other, value):
                raise CheckpointError(f"Sea-RAFT keys {key} and {target} differ: they must be one BatchNorm registered twice")
            continue
        out[target or key] = value
    diff = diff_state_dict(out, expected, dtype_ok=_dtype_ok)
    if diff:
        raise CheckpointError(f"Sea-RAFT state dict does not fit {_config_name(config)}: {diff.describe()}")
    return {k: out[k] for k in expected}


def _dtype_ok(key: str, value: Tensor) -> bool:
    """Floating-point weights and statistics; an integer BatchNorm step counter."""
    if key.endswith("num_batches_tracked"):
        return not (value.dtype.is_floating_point or value.dtype == torch.bool)
    return value.dtype.is_floating_point


def _config_name(config: SeaRAFTConfig) -> str:
    variant = variant_of(config)
    if variant is not None:
        return f"variant {variant.value}"
    return f"the given config (trunk {config.trunk_blocks}, dim {config.dim})"


def sea_raft_weights(obj: object, variant: Variant | str | None = None,
                     option: str = "variant") -> tuple[SeaRAFTConfig, dict[str, Tensor]]:
    """The configuration and the ``SeaRAFT(config)`` state dict (checked strictly) of a loaded file.

    Accepted: a released state dict (S or M read from the trunk; ``variant`` S, M or L insists, L being
    M's weights run for 12 iterations), also inside a training-checkpoint dict; this project's
    ``{'config', 'state_dict'}`` of any widths, which an asked ``variant`` must equal.
    option: how the caller names its variant setting in the mismatch message (e.g. "--sea-raft-variant").
    Raises CheckpointError without a file name (the caller adds its own), ValueError for an unknown variant.
    """
    asked = None if variant is None else parse_variant(variant)
    if isinstance(obj, Mapping) and fmt.CONFIG_KEY in obj and isinstance(obj.get(fmt.STATE_DICT_KEY), Mapping):
        config = fmt.dataclass_from_dict(SeaRAFTConfig, obj[fmt.CONFIG_KEY], "its config entry")
        if asked is not None and config != SeaRAFTConfig.for_variant(asked):
            raise CheckpointError(f"holds a Sea-RAFT of its own config ({variant_label(config)}), "
                                  f"{option} {asked.value} was asked")
        return config, remap_sea_raft(obj[fmt.STATE_DICT_KEY], config)
    state = unwrap_state_dict(obj)
    if state is None:
        raise CheckpointError(f"not a Sea-RAFT checkpoint: it looks like {describe(obj)}")
    found = detect_variant(state)
    if asked is not None and TRUNK_BLOCKS[asked] != TRUNK_BLOCKS[found]:
        hint = " (L runs M weights for 12 iterations)" if asked is Variant.L else ""
        raise CheckpointError(f"holds variant {found.value} weights, {option} {asked.value} was asked{hint}")
    config = SeaRAFTConfig.for_variant(asked or found)
    return config, remap_sea_raft(state, config)


def _read(path: Path) -> object:
    """The object in a Sea-RAFT file: FileNotFoundError if there is none, CheckpointError if unreadable."""
    if not path.is_file():
        raise FileNotFoundError(f"Sea-RAFT checkpoint {path} does not exist")
    try:
        return load_weights_file(path)
    except WeightsFileError as e:
        raise CheckpointError(f"{path.name}: {e.reason}") from None


def read_state_dict(path: str | Path) -> dict[str, Tensor]:
    """The Sea-RAFT state dict inside a ``.pth`` (torch.load, weights_only) or ``.safetensors`` file.

    Unwraps a training-checkpoint dict (``model_state`` / ``state_dict``) and a ``module.`` prefix.
    Raises FileNotFoundError, or CheckpointError saying what the file looks like instead.
    """
    path = Path(path)
    obj = _read(path)
    state = unwrap_state_dict(obj)
    if state is None:
        raise CheckpointError(f"{path.name}: not a Sea-RAFT checkpoint: it looks like {describe(obj)}")
    return state


def load_sea_raft(
    path: str | Path,
    variant: Variant | str | None = None,
    *,
    sampler: Sampler | str = Sampler.GRID,
    option: str = "variant",
) -> SeaRAFT:
    """Build Sea-RAFT for the file's weights (``sea_raft_weights``) and load them strictly; in eval mode.

    variant: None to take the detected one (S or M); S, M or L to insist (L = M weights, 12 iterations).
    option: how the caller names its variant setting in the mismatch message (e.g. "--sea-raft-variant").
    Raises FileNotFoundError, or CheckpointError starting with the file's name.
    """
    path = Path(path)
    obj = _read(path)
    try:
        config, state = sea_raft_weights(obj, variant, option)
    except CheckpointError as error:
        raise CheckpointError(f"{path.name}: {error}") from None
    model = SeaRAFT(config, sampler=sampler)
    model.load_state_dict(state, strict=True)
    return model.eval()
