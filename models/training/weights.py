"""Starting weights: a training checkpoint of ours or an official MVOFormer file, loaded into the network.

Stage 2 starts the full model from the flow-only stage-1 weights: the keys only the full model has (the
shared motion-semantic block and each decoder layer's ``cross_attn_feature``) keep their initialisation.
Any other missing, unexpected or misshapen key is an error naming the keys.
"""

from __future__ import annotations

import re
from pathlib import Path

from torch import Tensor

from mvoformer.models.weights_file import WeightsFileError, load_weights_file, strip_module_prefix
from mvoformer.models.mvoformer import CheckpointError, PoseNetwork, load_mvoformer_state
from mvoformer.models.training.checkpoint import TrainingCheckpointError, read_training_checkpoint

SEMANTIC_ONLY = re.compile(r"decoder\.(motion_semantic\.|layers\.\d+\.cross_attn_feature\.)")


def _names(keys: list[str], limit: int = 4) -> str:
    keys = sorted(keys)
    return ", ".join(keys[:limit]) + (f" (+{len(keys) - limit} more)" if len(keys) > limit else "")


def read_initial_state(path: str | Path) -> tuple[dict[str, Tensor], str]:
    """(PoseNetwork state dict, a description) from ours or an official checkpoint."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"init_from: no such file '{path}'")
    try:
        _, state, meta = read_training_checkpoint(path)
        return state, f"{path} (epoch {meta.get('epoch')})"
    except TrainingCheckpointError as ours:
        try:
            checkpoint = load_mvoformer_state(path)
        except CheckpointError as error:
            raise ValueError(f"init_from: neither a training checkpoint of ours ({ours}) nor an official "
                             f"MVOFormer file ({error})") from None
    return checkpoint.network_state, f"{path} (official {checkpoint.configuration.value})"


def load_initial_state(network: PoseNetwork, state: dict[str, Tensor], source: str) -> list[str]:
    """Load ``state``; returns the keys kept at their initialisation (semantic-only keys of a flow-only file)."""
    own = network.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    wrong = [f"{k} {tuple(state[k].shape)} != {tuple(own[k].shape)}" for k in own
             if k in state and state[k].shape != own[k].shape]
    kept = [k for k in missing if network.config.semantic and SEMANTIC_ONLY.match(k)]
    missing = [k for k in missing if k not in kept]
    if kept and len(kept) != sum(1 for k in own if SEMANTIC_ONLY.match(k)):
        missing += kept  # a partial semantic block is not a flow-only model
    problems = [f"{what}: {_names(keys)}" for what, keys in
                (("missing keys", missing), ("unexpected keys", unexpected), ("shape mismatch", wrong)) if keys]
    if problems:
        raise ValueError(f"init_from {source}: does not fit the configured model: " + "; ".join(problems))
    network.load_state_dict({**own, **state}, strict=True)
    return kept


def load_resnet_weights(network: PoseNetwork, path: str | Path) -> int:
    """ImageNet ResNet weights (a torchvision state-dict file, e.g. ``resnet50-0676ba61.pth``) into the
    flow encoder, as the official backbone starts (``Network/Model/backbone.py``: torchvision
    ``pretrained=True``, then conv1 replaced by a new 4-channel conv). conv1, ``fc.*`` and
    ``num_batches_tracked`` are skipped; every other tensor must match. Returns the number loaded."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"resnet_weights: no such file '{path}'")
    try:
        state = load_weights_file(path)
    except WeightsFileError as error:
        raise ValueError(f"resnet_weights {path}: {error.reason}") from None
    if not isinstance(state, dict) or not all(isinstance(v, Tensor) for v in state.values()):
        raise ValueError(f"resnet_weights {path}: expected a plain state dict of a torchvision ResNet")
    state = strip_module_prefix(state)
    state = {k: v for k, v in state.items()
             if not (k.startswith("fc.") or k.endswith("num_batches_tracked") or k == "conv1.weight")}
    own = {k.removeprefix("resnet."): v for k, v in network.state_dict().items()
           if k.startswith("resnet.") and k != "resnet.conv1.weight"}
    missing, unexpected = [k for k in own if k not in state], [k for k in state if k not in own]
    wrong = [f"{k} {tuple(state[k].shape)} != {tuple(own[k].shape)}" for k in own
             if k in state and state[k].shape != own[k].shape]
    problems = [f"{what}: {_names(keys)}" for what, keys in
                (("missing keys", missing), ("unexpected keys", unexpected), ("shape mismatch", wrong)) if keys]
    if problems:
        raise ValueError(f"resnet_weights {path}: not a torchvision ResNet of the configured widths: "
                         + "; ".join(problems))
    network.resnet.load_state_dict({"conv1.weight": network.resnet.conv1.weight.detach(), **state}, strict=True)
    return len(state)
