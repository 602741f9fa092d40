"""Reading a weights file, the one way every loader of the project does it.

``.safetensors`` with the ``safetensors`` package (a format that holds no code); anything else with
``torch.load(weights_only=True)`` (never unpickling code), with numpy scalars allowed because training
scripts often store ``best_result`` or ``epoch`` as numpy numbers beside the weights. Failures are one
``WeightsFileError`` whose ``reason`` is a short line, so each loader can name the file and its role in
its own message.

Also what every loader does with the object next: ``strip_module_prefix`` (a DDP-wrapped save) and
``describe_weights`` (which other model's weights a wrong file holds, for the loader's error message);
and ``sha256_file``, the hash a loaded checkpoint is recorded with.
"""

from __future__ import annotations

import hashlib
import os
import warnings
from collections.abc import Mapping
from pathlib import Path

import safetensors.torch
import torch
from safetensors import SafetensorError
from torch import Tensor

from mvoformer.models.checkpoint_error import WeightsFileError
from mvoformer.models.state_dict import listing

MODULE_PREFIX = "module."  # (Distributed)DataParallel's
WRAPPERS = ("model_state", "state_dict")  # keys of training-checkpoint dicts that hold the state dict


def _numpy_scalar_globals() -> list:
    import numpy as np

    core = getattr(np, "_core", None) or np.core  # numpy 2 renamed np.core
    dtypes = [type(np.dtype(t)) for t in (np.float64, np.float32, np.int64, np.int32, np.bool_)]
    return [core.multiarray.scalar, np.dtype, *dtypes]


def _first_line(error: BaseException) -> str:
    lines = [line.strip() for line in str(error).splitlines() if line.strip()] or [type(error).__name__]
    # weights_only refusals bury the class they refused a few lines down: that line says most; otherwise
    # the first sentence (torch follows it with a paragraph of advice)
    return next((line for line in lines if "Unsupported global" in line), lines[0].split(". ")[0])


def load_weights_file(path: str | os.PathLike) -> object:
    """The object stored in ``path``: a dict of tensors for safetensors, whatever torch.save wrote otherwise.

    Raises ``WeightsFileError`` with reason "no such file" or "not a readable checkpoint (...)".
    """
    path = Path(path)
    if not path.is_file():
        raise WeightsFileError(path, "not a file" if path.exists() else "no such file")
    if path.suffix == ".safetensors":
        try:
            return safetensors.torch.load_file(path, device="cpu")
        except SafetensorError as error:  # a bad header or bad offsets: the package's message, on one line
            raise WeightsFileError(path, f"not a readable checkpoint (not valid safetensors: {_first_line(error)})"
                                   ) from None
    try:
        with torch.serialization.safe_globals(_numpy_scalar_globals()), warnings.catch_warnings():
            # torch warns in a paragraph about pickle protocols it may not read; the refusal, if any, says it
            warnings.filterwarnings("ignore", message="Detected pickle protocol", category=UserWarning)
            return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # pickle, zip and weights_only refusals alike: the file is not ours to read
        raise WeightsFileError(path, f"not a readable checkpoint ({_first_line(error)})") from None


def sha256_file(path: str | os.PathLike) -> str:
    """The file's sha256 (hex), read in 1 MiB blocks: checkpoints are hundreds of MB. The export's manifest
    records it; the runtime checks its own graph files with its own copy, being torch-free."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(1 << 20):
            digest.update(block)
    return digest.hexdigest()


def strip_module_prefix(state: Mapping[str, object]) -> dict[str, object]:
    """``state`` without the ``module.`` prefix when every key carries it (a DDP-wrapped save); else a copy."""
    if state and all(isinstance(k, str) and k.startswith(MODULE_PREFIX) for k in state):
        return {k[len(MODULE_PREFIX):]: v for k, v in state.items()}
    return dict(state)


def describe_weights(obj: object, wanted: str) -> str:
    """What a loaded object that is not ``wanted`` (e.g. "a DINOv3 ViT") looks like, in a few words.

    For messages "... it looks like <this>": a non-dict, an optimizer state, a training-checkpoint dict
    (and what its state dict looks like), or the state dict of one of the models users mix up (MVOFormer,
    this project's PoseNetwork, Sea-RAFT, DINOv3 in Meta's or HF's layout, other ViTs, ConvNeXt,
    torchvision ResNet); otherwise its first keys. Each loader asks only after its own check failed.
    """
    if not isinstance(obj, Mapping):
        return f"a {type(obj).__name__}, not a state dict"
    keys = [str(k) for k in obj]
    if not keys:
        return "an empty state dict"
    if {"state", "param_groups"} <= set(keys):
        return "an optimizer state dict"
    inner = next((obj[k] for k in WRAPPERS if isinstance(obj.get(k), Mapping)), None)
    if inner is not None:
        inside = describe_weights(inner, wanted)
        return f"a training checkpoint dict (keys: {listing(keys, 6)}); its state dict is {inside}"
    non_tensors = [k for k, v in zip(keys, obj.values()) if not isinstance(v, Tensor)]
    if non_tensors:
        return f"a dict with non-tensor entries ({listing(non_tensors, 4)}), not a state dict"
    keys = [str(k) for k in strip_module_prefix(obj)]

    def has(*prefixes: str) -> bool:
        return any(k.startswith(prefixes) for k in keys)

    if has("resnet.", "decoder.layers.", "head.heads."):
        return "a PoseNetwork state dict in this project's own names (use PoseNetwork.load_state_dict)"
    if has("fp_transformer.", "backbone.0.body.", "query_embed."):
        if has("dinov3.dinov3."):
            return "an MVOFormer checkpoint with DINOv3 weights"
        return "an MVOFormer checkpoint without DINOv3 weights (no dinov3.dinov3.* keys: the stage-1 flow-only model?)"
    if has("fnet.", "cnet.", "update_block."):
        return "a Sea-RAFT checkpoint (fnet/cnet/update_block keys)"
    if "pos_embed" in keys and has("blocks."):
        return "a ViT with a learned pos_embed (DINOv2 or timm style), not DINOv3's RoPE ViT"
    if has("cls_token", "storage_tokens") or any(".attn.qkv." in k for k in keys):
        return "a DINOv3 backbone state dict (cls_token, blocks.*.attn.qkv.* keys)"
    if has("embeddings.cls_token", "embeddings.patch_embeddings.", "layer.0.attention."):
        return "a Hugging Face DINOv3 state dict (embeddings.*, layer.*.attention.* keys)"
    if has("downsample_layers.", "stages."):
        return "a ConvNeXt backbone (downsample_layers/stages keys)"
    if "conv1.weight" in keys and has("layer1."):
        return "a torchvision ResNet state dict (conv1/layer1 keys)"
    return f"{len(keys)} keys, none of {wanted} (first: {listing(keys, 3)})"
