"""The modules that become ONNX graphs: tensors in, a fixed tuple of tensors out, one per contract graph.

Each wraps an eval-mode torch model built with ``Sampler.GATHER`` and exposes exactly the contract's
inputs, in the contract's order (``runtime/contract.py``). Shapes are for batch 1 at the traced size
H x W; every graph is static in shape.
"""

from __future__ import annotations

from torch import Tensor, nn

from mvoformer.models.dinov3 import SemanticTokens
from mvoformer.models.mvoformer import DeployedPoseNetwork, PoseNetwork
from mvoformer.models.sea_raft import SeaRAFT


class FlowFeaturesGraph(nn.Module):
    """Sea-RAFT's fnet on one frame, computed once per frame and reused by the two pairs it belongs to."""

    def __init__(self, sea_raft: SeaRAFT) -> None:
        super().__init__()
        self.sea_raft = sea_raft.eval()

    def forward(self, image: Tensor) -> tuple[Tensor]:
        # image (1, 3, H, W) RGB [0, 255] -> features (1, 256, H/8, W/8)
        return (self.sea_raft.features(image),)


class FlowGraph(nn.Module):
    """Sea-RAFT flow t-1 -> t from both frames and their fnet features: context encoder, a fixed number of
    refinement steps (unrolled at trace time), one convex upsampling of the flow after the last step."""

    def __init__(self, sea_raft: SeaRAFT) -> None:
        super().__init__()
        self.sea_raft = sea_raft.eval()

    def forward(self, image1: Tensor, image2: Tensor, features1: Tensor, features2: Tensor) -> tuple[Tensor]:
        # image1, image2 (1, 3, H, W); features1, features2 (1, 256, H/8, W/8) -> flow (1, 2, H, W) pixels
        return (self.sea_raft.final_flow(image1, image2, features1, features2),)


class DinoGraph(nn.Module):
    """DINOv3 patch tokens of one frame; the /255, the aspect-keeping resize and the ImageNet normalisation
    are inside the graph, so the runtime feeds the same image as to the flow graphs."""

    def __init__(self, tokens: SemanticTokens) -> None:
        super().__init__()
        self.tokens = tokens.eval()

    def forward(self, image: Tensor) -> tuple[Tensor]:
        # image (1, 3, H, W) RGB [0, 255] -> tokens (1, C, h, w); 480x640 -> (1, 384, 24, 32)
        return (self.tokens(image),)


class FlowOnlyPoseNetworkGraph(nn.Module):
    """The stage-1 pose network (graph ``decoder``): motion from flow and the intrinsics layer."""

    def __init__(self, network: PoseNetwork) -> None:
        super().__init__()
        # The attribute names the graph's initializers (decoder.network.*): kept, so exports stay byte-identical.
        self.decoder = DeployedPoseNetwork(network)

    def forward(self, flow: Tensor, intrinsics: Tensor) -> tuple[Tensor]:
        # flow, intrinsics (1, 2, H, W) -> motion (1, 6) = cat(t[-1], r[-1]) * pose_std
        (motion,) = self.decoder(flow, intrinsics)
        return (motion,)


class FullPoseNetworkGraph(nn.Module):
    """The full pose network (graph ``decoder``): motion and the last layer's uncertainty from flow,
    intrinsics and the DINO tokens of frames t-1 and t."""

    def __init__(self, network: PoseNetwork) -> None:
        super().__init__()
        self.decoder = DeployedPoseNetwork(network)  # named as in FlowOnlyPoseNetworkGraph

    def forward(self, flow: Tensor, intrinsics: Tensor, tokens_prev: Tensor, tokens: Tensor) -> tuple[Tensor, Tensor]:
        # flow, intrinsics (1, 2, H, W); tokens_prev, tokens (1, C, h, w)
        # -> motion (1, 6), uncertainty (1, 1, h, w)
        motion, uncertainty = self.decoder(flow, intrinsics, tokens_prev, tokens)
        return motion, uncertainty
