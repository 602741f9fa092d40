"""Training checkpoints: one file holds what export needs and everything a bit-identical resume needs.

Format (``torch.save`` of plain values and tensors, read with ``torch.load(weights_only=True)``)::

    {
      "format": "mvoformer-train", "version": 1,
      "model_state":     PoseNetwork.state_dict()  (this project's names),
      "config":          MVOFormerConfig as a dict (models.checkpoint_format.config_to_dict),
      "train_config":    TrainConfig as a nested dict (config.train_config_to_dict),
      "optimizer_state": OfficialAdamW.state_dict(),
      "scheduler_state": {"epoch", "epochs", "base_lr"},
      "scaler_state":    GradScaler.state_dict() (fp16 only) or None,
      "epoch":           completed epochs,
      "batch":           batches done in epoch `epoch` (0 at an epoch boundary),
      "step":            optimizer steps taken (skipped non-finite steps included),
      "epoch_loss":      [sum, count] of the current epoch's losses so far (a mid-epoch resume continues it),
      "rng":             {"torch": CPU generator state, "cuda": [per-device states] or None},
      "data_fingerprint": DatasetIndex.fingerprint() (a resume on other data is refused),
      "input_size":      [H, W],
      "flow_source":     "dis" (flow = dis / dis_online) or "sea_raft" (stored flows),
      "dis":             DISParams as a dict (DIS models only),
      "dinov3_state":    the frozen DINOv3 backbone (Meta layout; full models only),
      "dinov3_config":   its DINOv3Config as a dict (full models only),
      "loss":            mean training loss of the last completed epoch (None before one),
    }

``model_state`` + ``config`` (+ ``flow_source``, ``dis``, ``dinov3_*``) are the entries that
``models.checkpoint_format`` reads; ``read_training_checkpoint`` is the stable reader for other code.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from mvoformer.models.checkpoint_error import ConfigError, TrainingCheckpointError, WeightsFileError
from mvoformer.models.checkpoint_format import config_from_checkpoint, training_checkpoint
from mvoformer.models.mvoformer.config import MVOFormerConfig
from mvoformer.models.weights_file import load_weights_file

FORMAT = "mvoformer-train"
VERSION = 1
_NOT_META = ("model_state", "config", "optimizer_state")


def save_checkpoint(path: Path, payload: Mapping[str, Any]) -> Path:
    """Write ``{"format", "version", **payload}`` atomically (a partial file never has the final name)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save({"format": FORMAT, "version": VERSION, **payload}, tmp)
    os.replace(tmp, path)
    return path


def build_payload(model_state: Mapping[str, Tensor], config: MVOFormerConfig, **entries: Any) -> dict[str, Any]:
    """The dict ``save_checkpoint`` writes: model state and configuration, plus the entries listed above.

    The export format's own writer (``models.checkpoint_format.training_checkpoint``) lays it out, so the
    entries ``mvo-export`` reads have one owner."""
    return training_checkpoint({k: v.detach().cpu() for k, v in model_state.items()}, config, **entries)


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """The whole checkpoint dict (``weights_only=True``), checked to be ours."""
    path = Path(path)
    try:
        obj = load_weights_file(path)
    except WeightsFileError as error:
        raise TrainingCheckpointError(str(error)) from None
    if not isinstance(obj, Mapping) or obj.get("format") != FORMAT:
        hint = ("an official MVOFormer checkpoint: use it as init_from, or load it with "
                "mvoformer.models.mvoformer.load_mvoformer_state") if isinstance(obj, Mapping) and (
            "model_state" in obj or "query_embed.weight" in obj) else "not a training checkpoint of this project"
        raise TrainingCheckpointError(f"{path}: {hint} (no format '{FORMAT}')")
    if int(obj.get("version", 0)) > VERSION:
        raise TrainingCheckpointError(f"{path}: checkpoint version {obj.get('version')} is newer than this code "
                                      f"reads ({VERSION})")
    for key in ("model_state", "config"):
        if key not in obj:
            raise TrainingCheckpointError(f"{path}: the checkpoint has no '{key}' entry")
    return dict(obj)


def read_training_checkpoint(path: str | os.PathLike) -> tuple[MVOFormerConfig, dict[str, Tensor], dict[str, Any]]:
    """(network configuration, PoseNetwork state dict, meta) of a training checkpoint.

    meta: every other entry except the optimizer state (train_config, epoch, step, input_size,
    flow_source, dis, dinov3_state, dinov3_config, loss, ...). ``PoseNetwork(config).load_state_dict(state)``
    loads the state strictly.
    """
    obj = load_checkpoint(path)
    try:
        config = config_from_checkpoint(obj, str(path))
    except ConfigError as error:
        raise TrainingCheckpointError(str(error)) from None
    meta = {k: v for k, v in obj.items() if k not in _NOT_META}
    return config, dict(obj["model_state"]), meta
