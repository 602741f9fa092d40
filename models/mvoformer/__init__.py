"""The MVOFormer network: flow-intrinsics encoder, iterative pose decoder, motion-semantic block.

Reading order: config -> resnet, position, ms_deform_attn -> encoder -> attention, motion_semantic ->
decoder -> heads -> network; layout, configuration (full or flow-only) and checkpoint for the official
weights; warp and losses for training. DINOv3 is not here: the network takes its tokens as inputs.
"""

from mvoformer.models.mvoformer.checkpoint import CheckpointError, MVOFormerCheckpoint, load_mvoformer_state
from mvoformer.models.mvoformer.config import POSE_STD, MVOFormerConfig
from mvoformer.models.mvoformer.layout import official_layout, random_official_state
from mvoformer.models.mvoformer.losses import LossWeights, motion_targets, mvoformer_loss
from mvoformer.models.mvoformer.network import DeployedPoseNetwork, PoseNetwork
from mvoformer.models.mvoformer.warp import token_similarity, warp_tokens

__all__ = [
    "POSE_STD", "CheckpointError", "DeployedPoseNetwork", "LossWeights", "MVOFormerCheckpoint", "MVOFormerConfig",
    "PoseNetwork", "load_mvoformer_state", "motion_targets", "mvoformer_loss", "official_layout",
    "random_official_state", "token_similarity", "warp_tokens",
]
