"""Checkpoint files named on the command line -> the eval-mode torch models that the graphs are traced from.

Every model is built with ``Sampler.GATHER`` (no GridSample in any exported graph) and loaded strictly.
Accepted files (the project's own format is documented in ``models.checkpoint_format``):

- ``--mvoformer``: the official ``MVOFormer.pth`` (full, DINOv3 inside) or ``stage_1_model.pth``
  (flow-only), as ``{'model_state': ...}`` or a raw state dict; or this project's training checkpoint.
- ``--sea-raft``: a released Sea-RAFT ``.pth`` / HF ``.safetensors`` (variant S or M read from the trunk,
  L asked for explicitly), or ``{'config': ..., 'state_dict': ...}`` for other widths.
- ``--dinov3``: Meta's ViT-S/16 or ViT-S+/16 ``.pth``, an HF ``.safetensors``, or any MVOFormer file that
  carries ``dinov3.dinov3.*``; needed only when the MVOFormer file has no DINOv3 weights.

Errors are ``SourceError`` with one line naming the option and the file. The MVOFormer part is read in
``mvoformer_source``; this module adds Sea-RAFT, DINOv3, DIS and the checks between them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from mvoformer.export.files import CheckpointFile, SourceError, read_checkpoint, sha256_file
from mvoformer.export.mvoformer_source import DecoderSource, load_decoder
from mvoformer.models import sea_raft as raft
from mvoformer.models.dinov3 import CheckpointError as DINOv3CheckpointError
from mvoformer.models.dinov3 import DINOv3Config, SemanticTokens, load_dinov3
from mvoformer.models.mvoformer import MVOFormerConfig, PoseNetwork
from mvoformer.models.sampling import Sampler
from mvoformer.runtime.contract import Configuration, FlowSource
from mvoformer.runtime.dis_flow import PRESETS as DIS_PRESETS
from mvoformer.runtime.dis_flow import DISParams

__all__ = ["CheckpointFile", "ExportModels", "SourceError", "load_decoder", "load_flow_model", "load_semantic",
           "load_sources", "read_checkpoint", "sha256_file"]

@dataclass
class ExportModels:
    """Everything the graphs are built from, in eval mode, every sampler gather-only."""

    configuration: Configuration
    flow_source: FlowSource
    decoder: PoseNetwork
    sea_raft: raft.SeaRAFT | None = None  # None for DIS flow
    sea_raft_variant: str | None = None  # "S", "M", "L" or "custom"
    dino: SemanticTokens | None = None  # None for the flow-only configuration
    dino_variant: str | None = None  # "vits16plus", "vits16" or the config's name
    dis: DISParams | None = None  # the runtime's DIS parameters (flow_source dis only)
    checkpoints: dict[str, CheckpointFile | None] = field(default_factory=dict)  # mvoformer, sea_raft, dinov3
    notes: list[str] = field(default_factory=list)  # things the user should know, printed by the CLI

    @property
    def config(self) -> MVOFormerConfig:
        return self.decoder.config


# ---- Sea-RAFT ----------------------------------------------------------------------------------------

def load_flow_model(path: str | Path, variant: str | None = None) -> tuple[raft.SeaRAFT, str, CheckpointFile]:
    """Sea-RAFT (gather sampler, eval) by the models' one path (``sea_raft_weights``); its variant label."""
    obj, file = read_checkpoint(path, "--sea-raft")
    try:
        config, state = raft.sea_raft_weights(obj, variant, option="--sea-raft-variant")
    except ValueError as error:  # a CheckpointError, or an unknown variant name
        raise SourceError(f"--sea-raft {file.path}: {error}") from None
    model = raft.SeaRAFT(config, sampler=Sampler.GATHER)
    model.load_state_dict(state, strict=True)
    return model.eval(), raft.variant_label(config), file


# ---- DINOv3 ------------------------------------------------------------------------------------------

def load_semantic(state: Mapping[str, object], config: DINOv3Config | None,
                  label: str) -> tuple[SemanticTokens, str]:
    """SemanticTokens around the DINOv3 backbone of ``state`` (Meta, HF or nested MVOFormer layout)."""
    try:
        backbone = load_dinov3(state, config=config)
    except DINOv3CheckpointError as error:
        raise SourceError(f"{label}: {str(error).removeprefix('state dict: ')}") from None
    return SemanticTokens(backbone).eval(), backbone.config.name


# ---- everything --------------------------------------------------------------------------------------

def dis_params(preset: str | None, from_checkpoint: DISParams | None) -> DISParams:
    """The DIS parameters of the export: the checkpoint's (what it was trained on) unless a preset is asked."""
    if preset is not None and preset not in DIS_PRESETS:
        raise SourceError(f"--dis-preset must be one of {', '.join(DIS_PRESETS)}, got '{preset}'")
    if from_checkpoint is not None and preset is not None and preset != from_checkpoint.preset:
        raise SourceError(f"--dis-preset {preset} differs from the DIS preset the checkpoint was trained "
                          f"on ({from_checkpoint.preset})")
    if from_checkpoint is not None:
        return from_checkpoint
    return DISParams(preset) if preset is not None else DISParams()


def load_sources(mvoformer: str | Path, sea_raft: str | Path | None = None, dinov3: str | Path | None = None,
                 sea_raft_variant: str | None = None, flow_source: FlowSource | str | None = None,
                 configuration: Configuration | str | None = None, dis_preset: str | None = None) -> ExportModels:
    """Read and check every checkpoint of an export; see the module docstring for what each accepts."""
    decoder = load_decoder(mvoformer, configuration, dinov3_given=dinov3 is not None)
    notes: list[str] = [decoder.note] if decoder.note else []
    flow = _flow_source(flow_source, sea_raft, decoder, sea_raft_variant)
    if decoder.flow_source is not None and decoder.flow_source is not flow:
        notes.append(f"the checkpoint says it was trained on {decoder.flow_source.value} flow; "
                     f"this export uses {flow.value}")
    models = ExportModels(decoder.configuration, flow, decoder.network,
                          checkpoints={"mvoformer": decoder.file, "sea_raft": None, "dinov3": None}, notes=notes)
    if flow is FlowSource.SEA_RAFT:
        flow_model, variant, file = load_flow_model(sea_raft, sea_raft_variant)
        models.sea_raft, models.sea_raft_variant, models.checkpoints["sea_raft"] = flow_model, variant, file
    else:
        models.dis = dis_params(dis_preset, decoder.dis)
    if decoder.configuration is Configuration.FULL:
        _attach_dino(models, decoder, dinov3)
    elif dinov3 is not None:
        raise SourceError(f"--dinov3 is not used by the flow-only model of --mvoformer {decoder.file.path}")
    return models


def _flow_source(asked: FlowSource | str | None, sea_raft: str | Path | None, decoder: DecoderSource,
                 variant: str | None) -> FlowSource:
    if asked is not None:
        flow = FlowSource(asked)
    elif sea_raft is not None:
        flow = FlowSource.SEA_RAFT
    elif decoder.flow_source is FlowSource.DIS:
        flow = FlowSource.DIS
    else:
        raise SourceError("--sea-raft SEA-RAFT.pth is needed (or --flow-source dis for a model trained on "
                          "OpenCV DIS flow)")
    if flow is FlowSource.SEA_RAFT and sea_raft is None:
        raise SourceError("--flow-source sea_raft needs --sea-raft SEA-RAFT.pth")
    if flow is FlowSource.DIS and (sea_raft is not None or variant is not None):
        raise SourceError("--sea-raft / --sea-raft-variant are not used with --flow-source dis")
    return flow


def _attach_dino(models: ExportModels, decoder: DecoderSource, dinov3: str | Path | None) -> None:
    if dinov3 is not None:
        obj, file = read_checkpoint(dinov3, "--dinov3")
        if not isinstance(obj, Mapping):
            raise SourceError(f"--dinov3 {file.path}: holds a {type(obj).__name__}, not a state dict")
        if decoder.dinov3_state is not None:
            models.notes.append(f"--dinov3 {file.path.name} replaces the DINOv3 weights inside the MVOFormer file")
        state, label = obj, f"--dinov3 {file.path}"
    elif decoder.dinov3_state is not None:
        state, file, label = decoder.dinov3_state, decoder.file, f"--mvoformer {decoder.file.path} (its DINOv3 part)"
    else:
        raise SourceError(f"--mvoformer {decoder.file.path}: a full MVOFormer checkpoint without DINOv3 weights: "
                          "pass --dinov3 DINOV3.pth")
    models.dino, models.dino_variant = load_semantic(state, decoder.dinov3_config, label)
    models.checkpoints["dinov3"] = file
    width, expected = models.dino.backbone.config.embed_dim, models.config.token_dim
    if width != expected:
        raise SourceError(f"{label}: DINOv3 width {width} does not match the MVOFormer token width {expected}")
