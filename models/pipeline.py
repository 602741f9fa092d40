"""A torch reference of the whole odometry over a frame sequence: per-pair motions from torch models.

Two ways to compute the same numbers:

- default: the way the runtime chains the exported graphs (``mvoformer.runtime.odometry``): frame t's
  Sea-RAFT fnet features and DINO tokens are computed once, when t arrives, and reused for the pair
  (t, t+1); the flow comes from ``flow_from_features`` (one convex upsampling after the last step);
  the models keep the samplers they were built with (``Sampler.GATHER`` for the exported ones).
- ``official_style=True``: the way the official code runs (``Tester.py`` / ``infer.py``): for every pair
  DINOv3 on both frames as one batch and Sea-RAFT from the two images (fnet on both), upsampling after
  every iteration (``forward_all_iterations``, the last flow used), and ``F.grid_sample`` samplers.

Both must give the same motions up to float rounding; the runtime's must equal them within the export
tolerance table. Motions are [t, rotvec] * pose_std, NED camera frame, frame t in frame t-1.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from mvoformer.models.dinov3 import SemanticTokens
from mvoformer.models.mvoformer import PoseNetwork
from mvoformer.models.sampling import Sampler
from mvoformer.models.sea_raft import SeaRAFT


def with_sampler(model: SeaRAFT | PoseNetwork, sampler: Sampler) -> SeaRAFT | PoseNetwork:
    """A copy of ``model`` (same weights, eval mode) whose bilinear sampling uses ``sampler``."""
    copy = type(model)(model.config, sampler)
    copy.load_state_dict(model.state_dict(), strict=True)
    return copy.eval()


class TorchPipeline:
    """images -> per-pair motions, with Sea-RAFT flow (``sea_raft``) or flows given (DIS)."""

    def __init__(self, decoder: PoseNetwork, sea_raft: SeaRAFT | None = None, dino: SemanticTokens | None = None,
                 official_style: bool = False) -> None:
        if decoder.config.semantic and dino is None:
            raise ValueError("TorchPipeline: the full configuration needs the DINOv3 tokens module")
        if not decoder.config.semantic and dino is not None:
            raise ValueError("TorchPipeline: the flow-only configuration takes no DINOv3 module")
        self.official_style = official_style
        if official_style:
            decoder = with_sampler(decoder, Sampler.GRID)
            sea_raft = None if sea_raft is None else with_sampler(sea_raft, Sampler.GRID)
        self.decoder = decoder.eval()
        self.sea_raft = None if sea_raft is None else sea_raft.eval()
        self.dino = None if dino is None else dino.eval()

    @torch.no_grad()
    def motions(self, images: Sequence[Tensor] | Tensor, intrinsics: Tensor,
                flows: Sequence[Tensor] | None = None) -> Tensor:
        """images: N frames (1, 3, H, W) RGB [0, 255] (or one (N, 3, H, W) tensor); intrinsics (1, 2, H, W);
        flows: N - 1 flows (1, 2, H, W) t-1 -> t, required without Sea-RAFT. Returns (N - 1, 6)."""
        frames = [f.view(1, *f.shape[-3:]) for f in images]
        if self.sea_raft is None and (flows is None or len(flows) != len(frames) - 1):
            raise ValueError(f"TorchPipeline: without Sea-RAFT, {len(frames) - 1} flows are needed")
        pairs = self._official_pairs(frames, flows) if self.official_style else self._chained_pairs(frames, flows)
        return torch.cat([self._motion(flow, intrinsics, tokens) for flow, tokens in pairs])

    def _chained_pairs(self, frames: list[Tensor], flows: Sequence[Tensor] | None):
        """(flow, (tokens_prev, tokens)) per pair, each frame encoded once."""
        prev = None
        for t, image in enumerate(frames):
            cur = {"image": image}
            if self.sea_raft is not None:
                cur["features"] = self.sea_raft.features(image)  # (1, 256, H/8, W/8)
            if self.dino is not None:
                cur["tokens"] = self.dino(image)  # (1, C, h, w)
            if prev is not None:
                if self.sea_raft is not None:
                    flow = self.sea_raft.flow_from_features(prev["image"], image, prev["features"], cur["features"])[0]
                else:
                    flow = flows[t - 1]
                tokens = (prev["tokens"], cur["tokens"]) if self.dino is not None else None
                yield flow, tokens
            prev = cur

    def _official_pairs(self, frames: list[Tensor], flows: Sequence[Tensor] | None):
        """(flow, (tokens_prev, tokens)) per pair, everything recomputed from the pair's two images."""
        for t in range(1, len(frames)):
            image1, image2 = frames[t - 1], frames[t]
            if self.sea_raft is not None:
                flow = self.sea_raft.forward_all_iterations(image1, image2)[0][-1]  # (1, 2, H, W)
            else:
                flow = flows[t - 1]
            tokens = None
            if self.dino is not None:
                both = self.dino(torch.cat([image1, image2]))  # (2, C, h, w), one batch as the official code
                tokens = (both[:1], both[1:])
            yield flow, tokens

    def _motion(self, flow: Tensor, intrinsics: Tensor, tokens: tuple[Tensor, Tensor] | None) -> Tensor:
        out = self.decoder(flow, intrinsics, *(tokens or ()))
        return self.decoder.motion(out[0], out[1])  # (1, 6)
