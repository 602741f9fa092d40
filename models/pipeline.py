"""A torch reference of the whole odometry over a frame sequence: per-pair motions from torch models.

Two ways to compute the same numbers:

- default: the runtime's chain (`runtime.graph_chain.GraphChain`) over torch modules (`torch_chain`): frame
  t's Sea-RAFT fnet features and DINO tokens are computed once, when t arrives, and reused for the pair
  (t, t+1); the flow comes from ``final_flow`` (one convex upsampling after the last step); the
  models keep the samplers they were built with (``Sampler.GATHER`` for the exported ones).
- ``official_style=True``: the way the official code runs (``Tester.py`` / ``infer.py``): for every pair
  DINOv3 on both frames as one batch and Sea-RAFT from the two images (fnet on both), upsampling after
  every iteration (``forward_all_iterations``, the last flow used), and ``F.grid_sample`` samplers. Kept
  apart from the chain on purpose: it recomputes what the chain caches.

Both must give the same motions up to float rounding; the runtime's must equal them within the export
tolerance table. Motions are [t, rotvec] * pose_std, NED camera frame, frame t in frame t-1.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import torch
from torch import Tensor

from mvoformer.models.dinov3 import SemanticTokens
from mvoformer.models.mvoformer import PoseNetwork
from mvoformer.models.sampling import Sampler
from mvoformer.models.sea_raft import SeaRAFT
from mvoformer.runtime.contract import Configuration, Graph
from mvoformer.runtime.graph_chain import GraphChain


def with_sampler(model: SeaRAFT | PoseNetwork, sampler: Sampler) -> SeaRAFT | PoseNetwork:
    """A copy of ``model`` (same weights, eval mode) whose bilinear sampling uses ``sampler``."""
    copy = type(model)(model.config, sampler)
    copy.load_state_dict(model.state_dict(), strict=True)
    return copy.eval()


def torch_chain(pose_network: PoseNetwork, sea_raft: SeaRAFT | None = None,
                dino: SemanticTokens | None = None) -> GraphChain:
    """The runtime's graph chain with each graph computed by the torch model it is exported from."""

    def pose(feeds: dict[str, Tensor]) -> dict[str, Tensor]:
        tokens = (feeds["tokens_prev"], feeds["tokens"]) if "tokens" in feeds else ()
        out = pose_network(feeds["flow"], feeds["intrinsics"], *tokens)
        return {"motion": pose_network.motion(out[0], out[1])}  # (1, 6)

    compute = {Graph.POSE_NETWORK: pose}
    if sea_raft is not None:
        compute[Graph.FLOW_FEATURES] = lambda f: {"features": sea_raft.features(f["image"])}
        compute[Graph.FLOW] = lambda f: {"flow": sea_raft.final_flow(
            f["image1"], f["image2"], f["features1"], f["features2"])}
    if dino is not None:
        compute[Graph.DINO] = lambda f: {"tokens": dino(f["image"])}
    configuration = Configuration.FULL if pose_network.config.semantic else Configuration.FLOW_ONLY
    return GraphChain(compute, configuration, lambda graph, feeds: compute[graph](feeds))


class TorchPipeline:
    """images -> per-pair motions, with Sea-RAFT flow (``sea_raft``) or flows given (DIS)."""

    def __init__(self, pose_network: PoseNetwork, sea_raft: SeaRAFT | None = None, dino: SemanticTokens | None = None,
                 official_style: bool = False) -> None:
        if pose_network.config.semantic and dino is None:
            raise ValueError("TorchPipeline: the full configuration needs the DINOv3 tokens module")
        if not pose_network.config.semantic and dino is not None:
            raise ValueError("TorchPipeline: the flow-only configuration takes no DINOv3 module")
        self.official_style = official_style
        if official_style:
            pose_network = with_sampler(pose_network, Sampler.GRID)
            sea_raft = None if sea_raft is None else with_sampler(sea_raft, Sampler.GRID)
        self.sea_raft = None if sea_raft is None else sea_raft.eval()
        self.dino = None if dino is None else dino.eval()
        self.chain = torch_chain(pose_network.eval(), self.sea_raft, self.dino)

    @torch.no_grad()
    def motions(self, images: Sequence[Tensor] | Tensor, intrinsics: Tensor,
                flows: Sequence[Tensor] | None = None) -> Tensor:
        """images: N frames (1, 3, H, W) RGB [0, 255] (or one (N, 3, H, W) tensor); intrinsics (1, 2, H, W);
        flows: N - 1 flows (1, 2, H, W) t-1 -> t, required without Sea-RAFT. Returns (N - 1, 6)."""
        frames = [f.view(1, *f.shape[-3:]) for f in images]
        if self.sea_raft is None and (flows is None or len(flows) != len(frames) - 1):
            raise ValueError(f"TorchPipeline: without Sea-RAFT, {len(frames) - 1} flows are needed")
        pairs = self._official_pairs(frames, flows) if self.official_style else self._chained_pairs(frames, flows)
        return torch.cat([self.chain.pose(prev, cur, flow, intrinsics)["motion"] for prev, cur, flow in pairs])

    def _chained_pairs(self, frames: list[Tensor], flows: Sequence[Tensor] | None
                       ) -> Iterator[tuple[dict, dict, Tensor]]:
        """(encoded t-1, encoded t, flow) per pair, each frame encoded once."""
        prev = None
        for t, image in enumerate(frames):
            cur = self.chain.encode(image)
            if prev is not None:
                yield prev, cur, self.chain.flow(prev, cur) if self.sea_raft is not None else flows[t - 1]
            prev = cur

    def _official_pairs(self, frames: list[Tensor], flows: Sequence[Tensor] | None
                        ) -> Iterator[tuple[dict, dict, Tensor]]:
        """The same per pair, everything recomputed from the pair's two images."""
        for t in range(1, len(frames)):
            image1, image2 = frames[t - 1], frames[t]
            if self.sea_raft is not None:
                flow = self.sea_raft.forward_all_iterations(image1, image2)[0][-1]  # (1, 2, H, W)
            else:
                flow = flows[t - 1]
            prev, cur = {}, {}
            if self.dino is not None:
                both = self.dino(torch.cat([image1, image2]))  # (2, C, h, w), one batch as the official code
                prev["tokens"], cur["tokens"] = both[:1], both[1:]
            yield prev, cur, flow
