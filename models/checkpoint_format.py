"""This project's own checkpoint files, and the configuration dataclasses they carry as plain dicts.

Official files carry no configuration: their widths are read from the tensors. Files written by this
project's training code (and by the tests' tiny models, tests/support) carry it explicitly, so that any width exports.
All values are plain Python (str, int, float, bool, None, lists, dicts) so that
``torch.load(weights_only=True)`` reads them.

MVOFormer training checkpoint (``--mvoformer``)::

    {
      "model_state": {...},        # PoseNetwork.state_dict() (this project's names) or the official layout;
                                   # may hold the DINOv3 backbone under "dinov3.dinov3.*" (official layout)
      "config": {...},             # dataclasses.asdict(MVOFormerConfig) via config_to_dict: the widths,
                                   # semantic (full / flow-only), pose_std, every constant
      "dinov3_state": {...},       # optional: the DINOv3 backbone (Meta layout), if not in model_state
      "dinov3_config": {...},      # optional: DINOv3Config fields, for backbones of non-released widths
      "flow_source": "sea_raft",   # optional: the flow the model was trained on ("sea_raft" | "dis")
      "dis": {...},                # optional: DISParams fields of that DIS flow (runtime/dis_flow.py)
      ...                          # anything else (epoch, optimizer state, ...) is ignored
    }

Sea-RAFT of non-released widths (``--sea-raft``): ``{"config": SeaRAFTConfig fields, "state_dict": official
layout}``. Released files (``.pth`` / ``.safetensors``) need no config: the variant is read from the tensors.

``config_from_checkpoint`` is the one reader of the ``config`` entry; ``training_checkpoint`` the writer.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from enum import Enum
from typing import Any, TypeVar

from mvoformer.models.checkpoint_error import ConfigError
from mvoformer.models.mvoformer.config import MVOFormerConfig

T = TypeVar("T")

CONFIG_KEY = "config"
STATE_KEY = "model_state"
DINOV3_STATE_KEY = "dinov3_state"
DINOV3_CONFIG_KEY = "dinov3_config"
FLOW_SOURCE_KEY = "flow_source"
DIS_KEY = "dis"
STATE_DICT_KEY = "state_dict"


def _plain(value: Any) -> Any:
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


def config_to_dict(config: Any) -> dict[str, Any]:
    """A frozen configuration dataclass -> a dict of plain values (enums as their values, tuples as lists)."""
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        raise TypeError(f"config_to_dict needs a dataclass instance, got {type(config).__name__}")
    return {f.name: _plain(getattr(config, f.name)) for f in dataclasses.fields(config)}


def _tuples(value: Any) -> Any:
    return tuple(_tuples(v) for v in value) if isinstance(value, (list, tuple)) else value


def dataclass_from_dict(cls: type[T], values: Mapping[str, Any], what: str) -> T:
    """``cls(**values)`` with lists turned back into tuples; unknown fields or invalid values -> ConfigError.

    Fields absent from ``values`` keep their defaults (a file written before a field existed still loads).
    """
    if not isinstance(values, Mapping):
        raise ConfigError(f"{what}: the configuration is a {type(values).__name__}, not a dict of fields")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ConfigError(f"{what}: unknown {cls.__name__} fields: {', '.join(map(str, unknown))}")
    try:
        return cls(**{k: _tuples(v) for k, v in values.items()})
    except (TypeError, ValueError) as error:
        raise ConfigError(f"{what}: invalid {cls.__name__}: {error}") from None


def config_from_checkpoint(checkpoint: object, what: str = "checkpoint") -> MVOFormerConfig | None:
    """The MVOFormerConfig stored in a training checkpoint's ``config`` entry; None when it is not a training
    checkpoint (no ``config`` beside a ``model_state``: an official file, whose widths come from the tensors)."""
    if not isinstance(checkpoint, Mapping) or CONFIG_KEY not in checkpoint or STATE_KEY not in checkpoint:
        return None
    return dataclass_from_dict(MVOFormerConfig, checkpoint[CONFIG_KEY], what)


def training_checkpoint(model_state: Mapping[str, Any], config: MVOFormerConfig, **extra: Any) -> dict[str, Any]:
    """The dict to ``torch.save`` for a model that ``mvo-export`` must read back with its configuration.

    extra: the optional entries above (``dinov3_state``, ``dinov3_config`` as a dataclass or dict,
    ``flow_source``, ``dis``) and any bookkeeping of the caller (epoch, ...).
    """
    out: dict[str, Any] = {STATE_KEY: dict(model_state), CONFIG_KEY: config_to_dict(config)}
    for key, value in extra.items():
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            value = config_to_dict(value)
        out[key] = value.value if isinstance(value, Enum) else value
    return out
