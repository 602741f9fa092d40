"""Full or flow-only: the one rule for an official-layout MVOFormer state dict that does not say which it is.

Full when DINOv3 weights come with it: inside the file (``dinov3.dinov3.*``) or as a separate DINOv3 file.
The motion-semantic block decides nothing: the official builder registers it (and each decoder layer's
``cross_attn_feature``) in the stage-1 flow-only model too, so stage-1 files may hold it as well.
Training checkpoints of this project need no rule: their ``config`` entry says ``semantic``.
"""

from __future__ import annotations

from collections.abc import Mapping

from mvoformer.models.mvoformer.layout import DINOV3_PREFIX
from mvoformer.runtime.contract import Configuration


def holds_dinov3(state: Mapping[str, object]) -> bool:
    """Whether a (``module.``-stripped) official state dict carries the DINOv3 backbone."""
    return any(str(k).startswith(DINOV3_PREFIX) for k in state)


def holds_semantic_block(state: Mapping[str, object]) -> bool:
    """Whether it carries any of the motion-semantic block (its copies or ``cross_attn_feature``)."""
    return any(".uncertainty_module." in str(k) or "cross_attn_feature." in str(k) for k in state)


def detect_configuration(state: Mapping[str, object], dinov3_given: bool = False) -> Configuration:
    """FULL if ``state`` holds DINOv3 weights or a DINOv3 file is given beside it, else FLOW_ONLY."""
    return Configuration.FULL if dinov3_given or holds_dinov3(state) else Configuration.FLOW_ONLY
