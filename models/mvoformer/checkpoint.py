"""Strict loading of official MVOFormer checkpoints into `PoseNetwork` (and the DINOv3 part aside).

Accepted: the `{'epoch', 'model_state', ...}` dict that `Tool/Utils/load_save.py` saves, or a raw
state dict, with or without a DDP `module.` prefix. Every key must be accounted for: the file must hold
exactly `official_layout(config)` (the widths are read from the tensors), the six copies of the shared
semantic block must be equal, and only these official tensors are dropped, each never used by the
official forward:

- `delta_ref_point.*`, `fp_transformer.decoder.delta_ref_point.*`: reference-point refinement MLPs,
  called only with `with_pose_refine` (False in the released config); the second name aliases the first.
- `fp_transformer.decoder.layers.{i}.norm1.*`: registered in `PoseDecoderLayer`, never called.
- `head.{conv1d_layer,MLP_trans,MLP_rot}.{L}.*`: the head is cloned L + 1 times, the forward uses L.
- `fp_transformer.decoder.layers.{i}.uncertainty_module.*` and `...decoder.uncertainty_module.{i>0}.*`:
  aliases of the one shared block (checked equal, loaded once from `uncertainty_module.0`).
- flow-only only: the semantic block and `cross_attn_feature.*`, built by the official code but
  unused without DINO features (accepted present or absent, never partly).
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import torch
from torch import Tensor

from mvoformer.models.checkpoint_error import CheckpointError
from mvoformer.models.mvoformer.config import MVOFormerConfig
from mvoformer.models.mvoformer.configuration import detect_configuration, holds_semantic_block
from mvoformer.models.mvoformer.layout import DINOV3_PREFIX, official_layout, semantic_block_prefixes
from mvoformer.models.state_dict import StateDictDiff, diff_state_dict, listing
from mvoformer.models.weights_file import describe_weights, load_weights_file, sha256_file, strip_module_prefix
from mvoformer.runtime.contract import Configuration

__all__ = ["CheckpointError", "MVOFormerCheckpoint", "load_mvoformer_state", "official_to_network_key",
           "infer_config", "official_layout"]


@dataclass(frozen=True)
class MVOFormerCheckpoint:
    configuration: Configuration
    config: MVOFormerConfig  # widths read from the tensors, the rest from the base config
    network_state: dict[str, Tensor]  # PoseNetwork(config).load_state_dict(network_state, strict=True)
    dinov3_state: dict[str, Tensor] | None  # the DINOv3 backbone's own keys (prefix stripped), unvalidated
    sha256: str | None  # of the file; None for an in-memory state dict
    source: str


# Official name -> ours, first match wins; applied to the kept keys only.
_RENAMES = [
    (r"backbone\.0\.body\.", "resnet."),
    (r"fp_transformer\.level_embed$", "level_embed"),
    (r"fp_transformer\.reference_points\.", "reference_points."),
    (r"fp_transformer\.encoder\.", "encoder."),
    (r"fp_transformer\.decoder\.uncertainty_module\.0\.temporal\.temporal_block\.0\.", "decoder.motion_semantic.temporal."),
    (r"fp_transformer\.decoder\.uncertainty_module\.0\.", "decoder.motion_semantic."),
    (r"fp_transformer\.decoder\.layers\.", "decoder.layers."),
    (r"head\.conv1d_layer\.(\d+)\.", r"head.heads.\1.conv."),
    (r"head\.MLP_trans\.(\d+)\.0\.0\.", r"head.heads.\1.translation.0."),
    (r"head\.MLP_trans\.(\d+)\.1\.0\.", r"head.heads.\1.translation.1."),
    (r"head\.MLP_trans\.(\d+)\.2\.", r"head.heads.\1.translation.3."),
    (r"head\.MLP_rot\.(\d+)\.0\.0\.", r"head.heads.\1.rotation.0."),
    (r"head\.MLP_rot\.(\d+)\.1\.0\.", r"head.heads.\1.rotation.1."),
    (r"head\.MLP_rot\.(\d+)\.2\.", r"head.heads.\1.rotation.3."),
    (r"(input_proj\.|query_embed\.)", r"\1"),
]


def _dropped(key: str, config: MVOFormerConfig) -> bool:
    """True for the official tensors that the official forward never reads (see the module docstring)."""
    n = config.decoder_layers
    if key.startswith(("delta_ref_point.", "fp_transformer.decoder.delta_ref_point.")):
        return True
    if re.match(r"fp_transformer\.decoder\.layers\.\d+\.(norm1\.|uncertainty_module\.)", key):
        return True
    if re.match(r"fp_transformer\.decoder\.uncertainty_module\.[1-9]\d*\.", key):
        return True
    if re.match(rf"head\.(conv1d_layer|MLP_trans|MLP_rot)\.{n}\.", key):
        return True
    if not config.semantic and ("cross_attn_feature." in key or ".uncertainty_module." in key):
        return True
    return False


def official_to_network_key(key: str, config: MVOFormerConfig) -> str | None:
    """Our `PoseNetwork` name for an official key, or None for a dropped one."""
    if _dropped(key, config):
        return None
    for pattern, repl in _RENAMES:
        if re.match(pattern, key):
            return re.sub("^" + pattern, repl, key, count=1)
    raise CheckpointError(f"no PoseNetwork name for official key {key!r}")


def _read(source) -> tuple[object, str | None, str]:
    if not isinstance(source, (str, os.PathLike)):
        return source, None, "<state dict>"
    path = Path(source)
    # A WeightsFileError is a CheckpointError already: "<path>: no such file" or "... not a readable checkpoint"
    return load_weights_file(path), sha256_file(path), str(path)


def _state_dict(obj: object, source: str) -> dict[str, Tensor]:
    if isinstance(obj, Mapping) and "model_state" in obj:
        obj = obj["model_state"]
    if not isinstance(obj, Mapping) or not obj:
        raise CheckpointError(f"{source}: expected a state dict or {{'model_state': ...}}, got {type(obj).__name__}")
    state = strip_module_prefix(obj)
    if "query_embed.weight" not in state or not any(str(k).startswith("fp_transformer.") for k in state):
        raise CheckpointError(f"{source}: not an MVOFormer checkpoint: it looks like "
                              f"{describe_weights(state, 'an MVOFormer network')}")
    bad = [k for k, v in state.items() if not isinstance(v, Tensor)]
    if bad:
        raise CheckpointError(f"{source}: non-tensor entries in the state dict: {listing(bad)}")
    return state


def _count(state: Mapping[str, Tensor], pattern: str) -> int:
    return len({m.group(1) for k in state if (m := re.match(pattern, k))})


def infer_config(state: Mapping[str, Tensor], semantic: bool, base: MVOFormerConfig | None = None) -> MVOFormerConfig:
    """The widths of an official-layout state dict; what tensors cannot tell comes from `base`.

    (GroupNorm groups, dropout, the constants and pose_std are not in the weights.)
    """
    base = base or MVOFormerConfig()
    try:
        q, d2 = state["query_embed.weight"].shape
        heads = state["fp_transformer.decoder.layers.0.self_attn.q_rms_norm.gamma"].shape[0]
        levels = state["fp_transformer.level_embed"].shape[0]
        attn = state["fp_transformer.decoder.layers.0.cross_attn.attention_weights.weight"].shape[0]
        widths = dict(
            semantic=semantic, hidden_dim=d2 // 2, num_queries=q, num_heads=heads, num_levels=levels,
            num_points=attn // (heads * levels),
            encoder_layers=_count(state, r"fp_transformer\.encoder\.layers\.(\d+)\."),
            decoder_layers=_count(state, r"fp_transformer\.decoder\.layers\.(\d+)\."),
            encoder_ffn_dim=state["fp_transformer.encoder.layers.0.linear1.weight"].shape[0],
            decoder_ffn_dim=state["fp_transformer.decoder.layers.0.ffn.mlp.0.weight"].shape[0],
            resnet_width=state["backbone.0.body.conv1.weight"].shape[0],
            resnet_depths=tuple(_count(state, rf"backbone\.0\.body\.layer{s}\.(\d+)\.") for s in (1, 2, 3, 4)),
            head_dims=(state["head.MLP_trans.0.0.0.weight"].shape[0], state["head.MLP_trans.0.1.0.weight"].shape[0]),
        )
        block = "fp_transformer.decoder.uncertainty_module.0."
        if block + "ffn.mlp.0.weight" in state:
            widths.update(token_ffn_dim=state[block + "ffn.mlp.0.weight"].shape[0],
                          token_dim=state[block + "ffn.mlp.0.weight"].shape[1])
        return replace(base, **widths)
    except KeyError as error:
        raise CheckpointError(f"cannot read the model widths: missing key {error.args[0]}") from None
    except ValueError as error:  # MVOFormerConfig's own validation
        raise CheckpointError(f"inconsistent model widths in the checkpoint: {error}") from None


def _check_copies(state: Mapping[str, Tensor], config: MVOFormerConfig, source: str) -> None:
    first, *others = semantic_block_prefixes(config)
    for key in (k for k in state if k.startswith(first)):
        rest = key[len(first):]
        for prefix in others:
            if not torch.equal(state[prefix + rest], state[key]):
                raise CheckpointError(f"{source}: the shared semantic block differs between its copies: "
                                      f"{prefix + rest} != {key}")


def load_mvoformer_state(source, configuration: Configuration | str | None = None,
                         base_config: MVOFormerConfig | None = None) -> MVOFormerCheckpoint:
    """Read an official checkpoint (path or already-loaded object) and check it key by key.

    configuration: None reads it from the file (``configuration.detect_configuration``: DINOv3 keys present
    = full; the motion-semantic block alone is a stage-1 file's too). base_config supplies what
    the tensors do not fix (default: the official values). Raises CheckpointError naming the offending
    keys for anything missing, unexpected, misshapen, or a semantic-block copy that differs.
    """
    obj, sha256, name = _read(source)
    state = _state_dict(obj, name)
    dino = {k[len(DINOV3_PREFIX):]: v for k, v in state.items() if k.startswith(DINOV3_PREFIX)}
    stray = [k for k in state if k.startswith("dinov3.") and not k.startswith(DINOV3_PREFIX)]
    if stray:
        raise CheckpointError(f"{name}: {StateDictDiff(unexpected=tuple(stray)).describe()}")
    configuration = detect_configuration(state) if configuration is None else Configuration(configuration)
    if configuration is Configuration.FLOW_ONLY and dino:
        raise CheckpointError(f"{name}: flow_only requested but the file holds dinov3.* keys (a full MVOFormer)")
    state = {k: v for k, v in state.items() if not k.startswith("dinov3.")}
    config = infer_config(state, configuration is Configuration.FULL, base_config)

    # The full model requires the block (its keys are reported missing if absent); flow-only takes it whole or not.
    has_block = configuration is Configuration.FULL or holds_semantic_block(state)
    expected = official_layout(config, semantic_block=has_block)
    diff = diff_state_dict(state, expected)
    if diff:
        raise CheckpointError(f"{name}: not the official {configuration.value} layout: {diff.describe()}")
    if has_block:
        _check_copies(state, config, name)

    network_state = {}
    for key in expected:
        ours = official_to_network_key(key, config)
        if ours is not None:
            network_state[ours] = state[key]
    return MVOFormerCheckpoint(configuration=configuration, config=config, network_state=network_state,
                               dinov3_state=dino or None, sha256=sha256, source=name)
