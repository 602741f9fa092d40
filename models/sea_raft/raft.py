"""Sea-RAFT: optical flow from two RGB frames (official ``core/raft.py: RAFT``).

Reading order: ``forward`` = ``features`` of each frame + ``flow_from_features``; the latter builds the
initial state from the context encoder, refines it ``config.iterations`` times against the correlation
pyramid and convex-upsamples once at the end. ``forward_all_iterations`` upsamples after every step as
the official code does (training, and to reproduce the official cost).

The iteration loop is a Python loop over a fixed count, so it unrolls under tracing; shape checks read
static shapes only. Nothing here downloads weights: build, then ``load_state_dict`` (see checkpoint.py).

``stage_timer`` is the one switch for profiling (benchmarks/_fps_torch.py): None by default; set to a
callable ``stage name -> context manager``, it is entered around the correlation pyramid (``"corr"``),
every lookup (``"corr"``) and every convex upsampling (``"upsample"``). It changes no number.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext

import torch
from torch import Tensor, nn

from mvoformer.models.sampling import Sampler

from .config import SeaRAFTConfig
from .corr import correlation_pyramid, lookup
from .extractor import ResNetEncoder
from .padding import pad_to_multiple_of_8, unpad
from .update import UpdateBlock
from .upsample import FACTOR, convex_upsample


def _head(in_dim: int, hidden: int, out_dim: int, kernel: int) -> nn.Sequential:
    """conv3x3 -> ReLU -> conv (indices 0 and 2, as in the checkpoint)."""
    return nn.Sequential(
        nn.Conv2d(in_dim, hidden, 3, padding=1), nn.ReLU(), nn.Conv2d(hidden, out_dim, kernel, padding=kernel // 2)
    )


def pixel_grid(height: int, width: int, like: Tensor) -> Tensor:
    """(1, 2, height, width): channel 0 the column x, channel 1 the row y, as floats."""
    ys = torch.arange(height, dtype=like.dtype, device=like.device).view(1, height, 1).expand(1, height, width)
    xs = torch.arange(width, dtype=like.dtype, device=like.device).view(1, 1, width).expand(1, height, width)
    return torch.stack([xs, ys], dim=1)


class SeaRAFT(nn.Module):
    """Sea-RAFT with the released module names (``cnet``, ``init_conv``, ``upsample_weight``, ``flow_head``,
    ``fnet``, ``update_block``).

    Images are RGB floats in [0, 255], (B, 3, H, W), any H, W whose padded 1/8 map keeps at least 2
    pixels at the coarsest correlation level (H, W > 120 for the released 4 levels). Flow is in pixels,
    frame 1 -> frame 2, (B, 2, H, W); info is (B, 4, H, W) = [mixture logits (2), raw log b (2)]
    (see mixture.py for the clamped parameters).
    """

    def __init__(self, config: SeaRAFTConfig | None = None, sampler: Sampler | str = Sampler.GRID) -> None:
        super().__init__()
        self.config = config if config is not None else SeaRAFTConfig()
        self.sampler = Sampler(sampler)
        d = self.config.dim
        self.cnet = ResNetEncoder(self.config, input_dim=6)
        self.init_conv = nn.Conv2d(2 * d, 2 * d, 3, padding=1)
        self.upsample_weight = _head(d, 2 * d, 9 * FACTOR * FACTOR, kernel=1)
        self.flow_head = _head(d, 2 * d, 6, kernel=3)  # flow (2), mixture logits (2), log b (2)
        self.fnet = ResNetEncoder(self.config, input_dim=3)
        self.update_block = UpdateBlock(self.config)
        self.stage_timer: Callable[[str], AbstractContextManager] | None = None  # see the module docstring

    # ---- public API -------------------------------------------------------------------------------

    def features(self, image: Tensor) -> Tensor:
        """fnet of one frame: image (B, 3, H, W) in [0, 255] -> (B, 2*dim, H'/8, W'/8), H', W' padded."""
        self._check_image(image, "image")
        return self.fnet(self._prepare(image))

    def flow_from_features(self, image1: Tensor, image2: Tensor, fmap1: Tensor, fmap2: Tensor) -> tuple[Tensor, Tensor]:
        """Final flow (B, 2, H, W) and info (B, 4, H, W), upsampled once after ``config.iterations`` steps.

        fmap1, fmap2: ``features(image1)``, ``features(image2)``.
        """
        height, width = image1.shape[-2:]
        net, flow, info = self._refine(image1, image2, fmap1, fmap2)
        up = self._upsample(net, torch.cat([FACTOR * flow, info], dim=1))  # (B, 6, H', W')
        return unpad(up[:, :2], height, width), unpad(up[:, 2:], height, width)

    def final_flow(self, image1: Tensor, image2: Tensor, fmap1: Tensor, fmap2: Tensor) -> Tensor:
        """``flow_from_features``' flow alone, (B, 2, H, W): the flow graph's output. The info channels are
        not upsampled (two thirds of the convex upsampling's work, for an output nobody reads); each
        channel is upsampled on its own, so the flow is the same."""
        height, width = image1.shape[-2:]
        net, flow, _info = self._refine(image1, image2, fmap1, fmap2)
        return unpad(self._upsample(net, FACTOR * flow), height, width)

    def forward(self, image1: Tensor, image2: Tensor) -> tuple[Tensor, Tensor]:
        """image1, image2 (B, 3, H, W) in [0, 255] -> flow (B, 2, H, W), info (B, 4, H, W)."""
        return self.flow_from_features(image1, image2, self.features(image1), self.features(image2))

    def forward_all_iterations(self, image1: Tensor, image2: Tensor) -> tuple[list[Tensor], list[Tensor]]:
        """Flows and infos upsampled at every step, as the official forward returns them.

        Lists of ``iterations + 1`` entries: the initial estimate from the context encoder, then one per
        step; entry -1 equals ``forward``. Shapes as in ``forward``.
        """
        height, width = image1.shape[-2:]
        fmap1, fmap2 = self.features(image1), self.features(image2)
        net, context, flow, info = self._initial_state(image1, image2, fmap1, fmap2)
        pyramid = self._pyramid(fmap1, fmap2)
        flows, infos = [], []
        for step in range(self.config.iterations + 1):
            if step > 0:
                net, flow, info = self._step(net, context, pyramid, flow)
            up = self._upsample(net, torch.cat([FACTOR * flow, info], dim=1))
            flows.append(unpad(up[:, :2], height, width))
            infos.append(unpad(up[:, 2:], height, width))
        return flows, infos

    # ---- parts ------------------------------------------------------------------------------------

    def _stage(self, name: str) -> AbstractContextManager:
        return nullcontext() if self.stage_timer is None else self.stage_timer(name)

    def _pyramid(self, fmap1: Tensor, fmap2: Tensor) -> tuple[Tensor, ...]:
        with self._stage("corr"):
            return correlation_pyramid(fmap1, fmap2, self.config.corr_levels)

    @staticmethod
    def _prepare(image: Tensor) -> Tensor:
        """[0, 255] -> [-1, 1], replicate-padded to multiples of 8."""
        return pad_to_multiple_of_8(2 * (image / 255.0) - 1.0)

    def _initial_state(self, image1: Tensor, image2: Tensor, fmap1: Tensor, fmap2: Tensor) -> tuple[Tensor, ...]:
        """Hidden state, context, flow (B, 2, h, w) and info (B, 4, h, w) at 1/8 before any step."""
        self._check_pair(image1, image2, fmap1, fmap2)
        pair = torch.cat([self._prepare(image1), self._prepare(image2)], dim=1)  # (B, 6, H', W')
        state = self.init_conv(self.cnet(pair))  # (B, 2d, h, w)
        net, context = torch.split(state, [self.config.dim, self.config.dim], dim=1)
        head = self.flow_head(net)  # (B, 6, h, w)
        return net, context, head[:, :2], head[:, 2:]

    def _step(self, net: Tensor, context: Tensor, pyramid: tuple[Tensor, ...], flow: Tensor) -> tuple[Tensor, ...]:
        """One refinement: (net, flow) -> (net, flow + delta, info) at 1/8."""
        # As the official code: no gradient through the sampling position (RAFT's detach).
        flow = flow.detach()
        coords = pixel_grid(*flow.shape[-2:], like=flow) + flow  # (B, 2, h, w) positions in frame 2
        with self._stage("corr"):
            corr = lookup(pyramid, coords, self.config.radius, self.sampler)  # (B, corr_channels, h, w)
        net = self.update_block(net, context, corr, flow)
        head = self.flow_head(net)
        return net, flow + head[:, :2], head[:, 2:]

    def _refine(self, image1: Tensor, image2: Tensor, fmap1: Tensor, fmap2: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Hidden state, flow and info at 1/8 after ``config.iterations`` steps."""
        net, context, flow, info = self._initial_state(image1, image2, fmap1, fmap2)
        pyramid = self._pyramid(fmap1, fmap2)
        for _ in range(self.config.iterations):
            net, flow, info = self._step(net, context, pyramid, flow)
        return net, flow, info

    def _upsample(self, net: Tensor, data: Tensor) -> Tensor:
        """Convex upsampling of data (B, C, h, w) (flow already x8, pixels) with the mask predicted from ``net``."""
        mask = 0.25 * self.upsample_weight(net)  # (B, 576, h, w)
        with self._stage("upsample"):
            return convex_upsample(data, mask)  # (B, C, H', W')

    # ---- static shape checks (plain ints under tracing: no data-dependent branching) ---------------

    def _check_image(self, image: Tensor, name: str) -> None:
        if image.dim() != 4 or image.shape[1] != 3:
            raise ValueError(f"Sea-RAFT {name} must be (B, 3, H, W) RGB, got {tuple(image.shape)}")
        h8, w8 = (-(-s // 8) for s in image.shape[-2:])
        smallest = (h8 >> (self.config.corr_levels - 1), w8 >> (self.config.corr_levels - 1))
        if min(smallest) < 2:
            raise ValueError(
                f"Sea-RAFT {name} of {tuple(image.shape[-2:])} is too small: its coarsest correlation level "
                f"would be {smallest} (needs >= 2 px each way, i.e. H, W > {8 * 2**self.config.corr_levels - 8})"
            )

    def _check_pair(self, image1: Tensor, image2: Tensor, fmap1: Tensor, fmap2: Tensor) -> None:
        self._check_image(image1, "image1")
        if image2.shape != image1.shape:
            raise ValueError(f"Sea-RAFT frames differ in shape: {tuple(image1.shape)} vs {tuple(image2.shape)}")
        b, _, h, w = image1.shape
        expected = (b, self.config.feature_dim, -(-h // 8), -(-w // 8))
        for name, fmap in (("fmap1", fmap1), ("fmap2", fmap2)):
            if tuple(fmap.shape) != expected:
                raise ValueError(f"Sea-RAFT {name} is {tuple(fmap.shape)}, expected {expected} for images {tuple(image1.shape)}")
