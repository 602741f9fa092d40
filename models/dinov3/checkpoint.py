"""Strict loading of DINOv3 ViT-S/16 and ViT-S+/16 weights from the files users bring.

Accepted: Meta's released ``.pth`` (a plain state dict, maybe with DataParallel's ``module.`` prefix), the
backbone nested in ``MVOFormer.pth`` under ``dinov3.dinov3.`` (inside ``model_state`` or a raw state
dict), and the Hugging Face ``DINOv3ViTModel`` layout (``.safetensors`` or a state dict). Everything is
turned into Meta's layout, checked key by key and shape by shape, then loaded with ``strict=True``.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping

import torch
from torch import Tensor

from mvoformer.models.checkpoint_error import CheckpointError, WeightsFileError
from mvoformer.models.mvoformer.layout import DINOV3_PREFIX
from mvoformer.models.state_dict import diff_state_dict, listing
from mvoformer.models.weights_file import describe_weights, load_weights_file, strip_module_prefix

from .config import PRESETS, DINOv3Config, preset
from .hf_layout import from_hf, is_hf_layout
from .layers import k_bias_mask
from .layout import official_layout
from .vit import DINOv3ViT


def load_dinov3(source: str | os.PathLike | Mapping[str, object], config: DINOv3Config | None = None) -> DINOv3ViT:
    """A DINOv3ViT in eval mode with the weights of ``source`` (a file path or a state dict).

    The variant comes from the keys (``detect_variant``) unless ``config`` is given. Raises CheckpointError.
    """
    label = str(source) if isinstance(source, (str, os.PathLike)) else "state dict"
    try:
        state = read_checkpoint(source) if isinstance(source, (str, os.PathLike)) else source
        state = extract_dinov3(state) or _model_state(state)
        state = remap_dinov3(state, config)
        config = config or preset(detect_variant(state))
    except CheckpointError as err:
        raise CheckpointError(f"{label}: {err}") from None
    model = DINOv3ViT(config)
    model.load_state_dict(state, strict=True)
    return model.eval()


def read_checkpoint(path: str | os.PathLike) -> Mapping[str, object]:
    """The dict inside a ``.pth`` (``torch.load(weights_only=True)``) or ``.safetensors`` file."""
    try:
        obj = load_weights_file(path)
    except WeightsFileError as err:
        raise CheckpointError(err.reason) from None
    if not isinstance(obj, Mapping):
        raise CheckpointError(f"holds a {type(obj).__name__}, not a state dict")
    return obj


def extract_dinov3(mvoformer_state: Mapping[str, object]) -> dict[str, Tensor] | None:
    """The DINOv3 state dict nested in an MVOFormer state (``dinov3.dinov3.*``), or None if it has none.

    Accepts the whole ``MVOFormer.pth`` dict (``model_state`` inside) or its raw state dict, with or
    without the ``module.`` prefix.
    """
    state = strip_module_prefix(_model_state(mvoformer_state))
    nested = {k[len(DINOV3_PREFIX):]: v for k, v in state.items() if k.startswith(DINOV3_PREFIX)}
    return nested or None


def remap_dinov3(state_dict: Mapping[str, object], config: DINOv3Config | None = None) -> dict[str, Tensor]:
    """Meta's layout, in the official key order, from a Meta or HF state dict; strictly checked.

    ``module.`` is stripped. ``config`` defaults to the preset that ``detect_variant`` finds.
    """
    state = _normalise(state_dict, config)
    config = config or preset(detect_variant(state))
    check_layout(state, config)
    return {key: state[key] for key in official_layout(config)}


def detect_variant(state_dict: Mapping[str, object]) -> str:
    """"vits16" (GELU MLP: ``mlp.fc1``) or "vits16plus" (SwiGLU: ``mlp.w1``), from a Meta or HF state dict.

    Raises CheckpointError for anything else, saying what the state dict looks like.
    """
    state = _normalise(state_dict, None)
    if "blocks.0.mlp.w1.weight" in state:
        name, ffn = "vits16plus", "SwiGLU"
    elif "blocks.0.mlp.fc1.weight" in state:
        name, ffn = "vits16", "MLP"
    else:
        raise CheckpointError("a DINOv3-like ViT without blocks.0.mlp.fc1 or blocks.0.mlp.w1: cannot tell the variant")
    width, depth, patch = _dims(state)
    expected = PRESETS[name]
    if (width, depth, patch) != (expected.embed_dim, expected.depth, expected.patch_size):
        raise CheckpointError(f"a DINOv3 ViT with width {width}, depth {depth}, patch {patch} and a {ffn} FFN: not "
                              f"ViT-S/16 or ViT-S+/16 (pass a DINOv3Config to load other sizes)")
    return name


def check_layout(state: Mapping[str, object], config: DINOv3Config) -> None:
    """Raise CheckpointError unless ``state`` has exactly the official keys and shapes for ``config``
    and every ``bias_mask`` is the K-third mask."""
    expected = official_layout(config)
    diff = diff_state_dict(state, expected)
    if diff:
        raise CheckpointError(f"not a DINOv3 {config.name} state dict: {diff.describe()}")
    bad_masks = [k for k in expected if k.endswith("bias_mask")
                 and not torch.equal(state[k].float(), k_bias_mask(expected[k][0]))]
    if bad_masks:
        raise CheckpointError(f"not a DINOv3 {config.name} state dict: {len(bad_masks)} bias_mask not the K-third "
                              f"mask (ones, zeros over [C, 2C)): {listing(bad_masks)}")


def describe(state: Mapping[str, object]) -> str:
    """What a non-DINOv3 state dict looks like, in a few words."""
    return describe_weights(state, "a DINOv3 ViT")


def _normalise(state_dict: Mapping[str, object], config: DINOv3Config | None) -> dict[str, Tensor]:
    """Strip ``module.``, convert the HF layout; raise if the result does not look like a DINOv3 ViT."""
    state = strip_module_prefix(state_dict)
    if state and all(isinstance(v, Tensor) for v in state.values()) and is_hf_layout(state):
        head = {} if config is None else {"head_dim": config.head_dim, "rope_base": config.rope_base}
        state = from_hf(state, **head)
    looks_dinov3 = ("patch_embed.proj.weight" in state and "pos_embed" not in state
                    and any(re.match(r"^blocks\.\d+\.attn\.qkv\.", k) for k in state))
    if not looks_dinov3:
        raise CheckpointError(f"not a DINOv3 ViT: looks like {describe(state)}")
    return state


def _dims(state: Mapping[str, Tensor]) -> tuple[int, int, int]:
    """(width, depth, patch size) read from the tensors."""
    weight = state["patch_embed.proj.weight"]  # (C, 3, p, p)
    depth = len({int(m.group(1)) for k in state if (m := re.match(r"^blocks\.(\d+)\.", k))})
    return int(weight.shape[0]), depth, int(weight.shape[-1])


def _model_state(state: Mapping[str, object]) -> Mapping[str, object]:
    """The ``model_state`` of an MVOFormer training checkpoint dict, else the mapping itself."""
    inner = state.get("model_state") if isinstance(state, Mapping) else None
    return inner if isinstance(inner, Mapping) else state

