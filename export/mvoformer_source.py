"""The MVOFormer checkpoint of an export (``--mvoformer``) -> the pose network and, if it has them, the
DINOv3 weights. Official files (``MVOFormer.pth``, ``stage_1_model.pth``) and this project's training
checkpoints (``models.checkpoint_format``) alike; the configuration is detected or checked.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from torch import Tensor

from mvoformer.export.files import CheckpointFile, SourceError, read_checkpoint
from mvoformer.models import checkpoint_format as fmt
from mvoformer.models.dinov3 import DINOv3Config
from mvoformer.models.mvoformer import MVOFormerConfig, PoseNetwork, load_mvoformer_state
from mvoformer.models.mvoformer.checkpoint import CheckpointError as MVOCheckpointError
from mvoformer.models.mvoformer.configuration import detect_configuration, holds_dinov3, holds_semantic_block
from mvoformer.models.mvoformer.layout import DINOV3_PREFIX
from mvoformer.models.sampling import Sampler
from mvoformer.models.state_dict import diff_state_dict, listing
from mvoformer.models.weights_file import strip_module_prefix
from mvoformer.runtime.contract import Configuration, FlowSource
from mvoformer.runtime.dis_flow import DISParams


@dataclass
class DecoderSource:
    configuration: Configuration
    network: PoseNetwork
    dinov3_state: dict[str, Tensor] | None
    dinov3_config: DINOv3Config | None
    flow_source: FlowSource | None  # what the checkpoint says it was trained on, if it says
    dis: DISParams | None
    file: CheckpointFile
    note: str | None = None  # what the user should know about how the file was read


def _own_names(state: Mapping[str, object]) -> bool:
    """Whether a state dict uses PoseNetwork's own names rather than the official ones."""
    return any(k.startswith(("resnet.", "decoder.layers.", "head.heads.")) for k in state)


def _load_network(config: MVOFormerConfig, state: Mapping[str, Tensor], label: str) -> PoseNetwork:
    network = PoseNetwork(config, Sampler.GATHER)
    diff = diff_state_dict(state, network.state_dict())
    if diff:
        raise SourceError(f"{label}: the state does not fit its config: {diff.describe()}")
    network.load_state_dict(dict(state), strict=True)
    return network.eval()


def _detect_configuration(obj: Mapping, dinov3_given: bool, label: str) -> tuple[Configuration | None, str | None]:
    """The configuration of an official file by the one rule (``detect_configuration``: full with DINOv3
    weights inside or --dinov3 given, else flow-only), and a note for the user where the file alone could be
    either; (None, None) for what is no MVOFormer state dict (the loader says what it is).

    Without DINOv3 weights inside, the motion-semantic block settles what the rule cannot: absent, the file
    cannot be full (--dinov3 is refused); present, it may be either (the official builder registers the
    block in stage 1 too, so ``stage_1_model.pth`` holds it): flow-only, as the file says nothing more,
    with a note that --dinov3 makes it the full model."""
    inner = obj.get(fmt.STATE_KEY, obj)
    state = strip_module_prefix(inner) if isinstance(inner, Mapping) else {}
    if state.get("query_embed.weight") is None:
        return None, None
    note = None
    if not holds_dinov3(state):
        block = holds_semantic_block(state)
        if dinov3_given and not block:
            raise SourceError(f"{label}: a flow-only MVOFormer checkpoint (no motion-semantic block): "
                              "--dinov3 is not used with it")
        if block and not dinov3_given:
            note = (f"{label} holds the motion-semantic block but no DINOv3 weights (as the official stage-1 "
                    "file does): exporting the flow-only configuration; pass --dinov3 DINOV3.pth for the full model")
    return detect_configuration(state, dinov3_given), note


def load_decoder(path: str | Path, configuration: Configuration | str | None = None,
                 dinov3_given: bool = False) -> DecoderSource:
    """The pose network of an MVOFormer checkpoint (official or this project's), and its DINOv3 weights if any.

    configuration: None detects it (full with DINOv3 weights inside or ``dinov3_given``, or by a training
    config's ``semantic``; an official file holding the motion-semantic block but no DINOv3 weights is read
    flow-only without ``dinov3_given``, saying so in ``note``).
    """
    obj, file = read_checkpoint(path, "--mvoformer")
    label = f"--mvoformer {file.path}"
    asked = None if configuration is None else Configuration(configuration)
    config = fmt.config_from_checkpoint(obj, label)
    if config is not None:
        return _load_training_checkpoint(obj, config, asked, file, label)
    if not isinstance(obj, Mapping):
        raise SourceError(f"{label}: not an MVOFormer checkpoint: it holds a {type(obj).__name__}")
    if fmt.STATE_KEY not in obj and isinstance(obj.get(fmt.STATE_DICT_KEY), Mapping):
        obj = obj[fmt.STATE_DICT_KEY]  # a {'state_dict': ...} wrapper: judge what it wraps
    note = None
    if asked is None:
        asked, note = _detect_configuration(obj, dinov3_given, label)
    try:
        ck = load_mvoformer_state(obj, asked)
    except MVOCheckpointError as error:
        raise SourceError(f"{label}: {str(error).removeprefix('<state dict>: ')}") from None
    network = PoseNetwork(ck.config, Sampler.GATHER)
    network.load_state_dict(ck.network_state, strict=True)
    return DecoderSource(ck.configuration, network.eval(), ck.dinov3_state, None, None, None, file, note)


def _load_training_checkpoint(obj: Mapping, config: MVOFormerConfig, asked: Configuration | None,
                              file: CheckpointFile, label: str) -> DecoderSource:
    configuration = Configuration.FULL if config.semantic else Configuration.FLOW_ONLY
    if asked is not None and asked is not configuration:
        raise SourceError(f"{label}: --configuration {asked.value} contradicts the checkpoint's config "
                          f"(semantic={config.semantic}, i.e. {configuration.value})")
    state = obj.get(fmt.STATE_KEY)
    if not isinstance(state, Mapping):
        raise SourceError(f"{label}: a training checkpoint with a config but no '{fmt.STATE_KEY}' state dict")
    state = strip_module_prefix(state)
    dino_state = {k[len(DINOV3_PREFIX):]: v for k, v in state.items() if k.startswith(DINOV3_PREFIX)} or None
    if dino_state is None and isinstance(obj.get(fmt.DINOV3_STATE_KEY), Mapping):
        dino_state = dict(obj[fmt.DINOV3_STATE_KEY])
    if _own_names(state):
        network = _load_network(config, {k: v for k, v in state.items() if not k.startswith(DINOV3_PREFIX)}, label)
    else:
        try:
            ck = load_mvoformer_state(obj, configuration, base_config=config)
        except MVOCheckpointError as error:
            raise SourceError(f"{label}: {str(error).removeprefix('<state dict>: ')}") from None
        if ck.config != config:
            diff = [f"{f} {getattr(config, f)} (tensors: {getattr(ck.config, f)})"
                    for f in fmt.config_to_dict(config) if getattr(config, f) != getattr(ck.config, f)]
            raise SourceError(f"{label}: the config entry disagrees with the tensors: {listing(diff)}")
        network = PoseNetwork(config, Sampler.GATHER)
        network.load_state_dict(ck.network_state, strict=True)
        network.eval()
    dino_config = None
    if obj.get(fmt.DINOV3_CONFIG_KEY) is not None:
        dino_config = fmt.dataclass_from_dict(DINOv3Config, obj[fmt.DINOV3_CONFIG_KEY], label)
    flow_source = obj.get(fmt.FLOW_SOURCE_KEY)
    try:
        flow_source = None if flow_source is None else FlowSource(flow_source)
        dis = None if obj.get(fmt.DIS_KEY) is None else DISParams.from_manifest(obj[fmt.DIS_KEY])
    except (ValueError, TypeError) as error:
        raise SourceError(f"{label}: {error}") from None
    return DecoderSource(configuration, network, dino_state, dino_config, flow_source, dis, file)
