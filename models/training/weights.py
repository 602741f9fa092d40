"""Starting weights: a training checkpoint of ours or an official MVOFormer file, loaded into the network.

Stage 2 starts the full model from the flow-only stage-1 weights: the keys only the full model has (the
shared motion-semantic block and each decoder layer's ``cross_attn_feature``) keep their initialisation.
Any other missing, unexpected or misshapen key is an error naming the keys.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

from torch import Tensor

from mvoformer.models.checkpoint_error import CheckpointError, TrainingCheckpointError, WeightsFileError
from mvoformer.models.mvoformer import PoseNetwork, load_mvoformer_state
from mvoformer.models.state_dict import diff_state_dict
from mvoformer.models.training.checkpoint import read_training_checkpoint
from mvoformer.models.weights_file import load_weights_file, strip_module_prefix

SEMANTIC_ONLY = re.compile(r"decoder\.(motion_semantic\.|layers\.\d+\.cross_attn_feature\.)")


def read_initial_state(path: str | Path) -> tuple[dict[str, Tensor], str]:
    """(PoseNetwork state dict, a description) from ours or an official checkpoint."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"init_from: no such file '{path}'")
    try:
        _, state, meta = read_training_checkpoint(path)
        return state, f"{path} (epoch {meta.get('epoch')})"
    except TrainingCheckpointError as ours:
        try:
            checkpoint = load_mvoformer_state(path)
        except CheckpointError as error:
            raise CheckpointError(f"init_from: neither a training checkpoint of ours ({ours}) nor an official "
                                  f"MVOFormer file ({error})") from None
    return checkpoint.network_state, f"{path} (official {checkpoint.configuration.value})"


def load_initial_state(network: PoseNetwork, state: dict[str, Tensor], source: str) -> list[str]:
    """Load ``state``; returns the keys kept at their initialisation (semantic-only keys of a flow-only file)."""
    own = network.state_dict()
    diff = diff_state_dict(state, own)
    kept = [k for k in diff.missing if network.config.semantic and SEMANTIC_ONLY.match(k)]
    if len(kept) != sum(1 for k in own if SEMANTIC_ONLY.match(k)):
        kept = []  # a partial semantic block is not a flow-only model: its keys stay missing
    diff = replace(diff, missing=tuple(k for k in diff.missing if k not in kept))
    if diff:
        raise CheckpointError(f"init_from {source}: does not fit the configured model: {diff.describe()}")
    network.load_state_dict({**own, **state}, strict=True)
    return kept


def load_resnet_weights(network: PoseNetwork, path: str | Path) -> int:
    """ImageNet ResNet weights (a torchvision state-dict file, e.g. ``resnet50-0676ba61.pth``) into the
    flow encoder, as the official backbone starts (``Network/Model/backbone.py``: torchvision
    ``pretrained=True``, then conv1 replaced by a new 4-channel conv). conv1, ``fc.*`` and
    ``num_batches_tracked`` are skipped; every other tensor must match. Returns the number loaded."""
    path = Path(path)
    try:
        state = load_weights_file(path)
    except WeightsFileError as error:
        raise CheckpointError(f"resnet_weights {path}: {error.reason}") from None
    if not isinstance(state, dict) or not all(isinstance(v, Tensor) for v in state.values()):
        raise CheckpointError(f"resnet_weights {path}: expected a plain state dict of a torchvision ResNet")
    state = strip_module_prefix(state)
    state = {k: v for k, v in state.items()
             if not (k.startswith("fc.") or k.endswith("num_batches_tracked") or k == "conv1.weight")}
    own = {k.removeprefix("resnet."): v for k, v in network.state_dict().items()
           if k.startswith("resnet.") and k != "resnet.conv1.weight"}
    diff = diff_state_dict(state, own)
    if diff:
        raise CheckpointError(f"resnet_weights {path}: not a torchvision ResNet of the configured widths: "
                              f"{diff.describe()}")
    network.resnet.load_state_dict({"conv1.weight": network.resnet.conv1.weight.detach(), **state}, strict=True)
    return len(state)
