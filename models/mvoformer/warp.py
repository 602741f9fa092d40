"""Training-side token warp: the previous frame's DINO tokens brought to the current frame by the flow.

Official `DINOv3.warp_feature` + cosine (`Network/Model/dinov3_module.py`): the flow is resized to the
token grid (bilinear, align_corners=True) with its values scaled by (w / W_f, h / H_f); each token x
reads prev(x - flow(x)) (bilinear, zeros, align_corners=True); a token is valid where x - flow(x) is
inside [0, w) x [0, h) and the interpolated ones-map exceeds 0.5. The cosine similarity of the current
tokens and the warped previous ones supervises the uncertainty; it carries no gradient.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from mvoformer.models.sampling import Sampler, bilinear_sample


def resize_flow(flow: Tensor, height: int, width: int) -> Tensor:
    """(B, 2, H_f, W_f) pixels -> (B, 2, height, width) in pixels of the new grid."""
    h_f, w_f = flow.shape[-2:]
    if (h_f, w_f) == (height, width):
        return flow
    small = F.interpolate(flow, size=(height, width), mode="bilinear", align_corners=True)
    return torch.stack([small[:, 0] * (float(width) / float(w_f)), small[:, 1] * (float(height) / float(h_f))], dim=1)


def warp_tokens(tokens_prev: Tensor, flow: Tensor, sampler: Sampler = Sampler.GRID) -> tuple[Tensor, Tensor]:
    """tokens_prev (B, C, h, w), flow (B, 2, H_f, W_f) t-1 -> t -> warped (B, C, h, w) zero where invalid,
    valid (B, 1, h, w) in {0, 1}."""
    b, _, h, w = tokens_prev.shape
    flow = resize_flow(flow.to(tokens_prev.dtype), h, w)
    xs = torch.arange(w, device=flow.device, dtype=flow.dtype).view(1, 1, w).expand(b, h, w)
    ys = torch.arange(h, device=flow.device, dtype=flow.dtype).view(1, h, 1).expand(b, h, w)
    src_x, src_y = xs - flow[:, 0], ys - flow[:, 1]  # (B, h, w) source pixel of each target token
    grid = torch.stack([2.0 * src_x / max(w - 1, 1) - 1.0, 2.0 * src_y / max(h - 1, 1) - 1.0], dim=-1)  # (B, h, w, 2)
    warped = bilinear_sample(tokens_prev, grid, align_corners=True, sampler=sampler)
    coverage = bilinear_sample(torch.ones_like(tokens_prev[:, :1]), grid, align_corners=True, sampler=sampler)
    inside = (src_x >= 0) & (src_x < w) & (src_y >= 0) & (src_y < h)
    valid = ((coverage * inside.unsqueeze(1).to(coverage.dtype)) > 0.5).to(tokens_prev.dtype)  # (B, 1, h, w)
    return warped * valid, valid


def token_similarity(tokens: Tensor, tokens_prev: Tensor, flow: Tensor,
                     sampler: Sampler = Sampler.GRID) -> tuple[Tensor, Tensor]:
    """cos(tokens, warp(tokens_prev)) (B, h, w) and valid (B, 1, h, w), both detached."""
    warped, valid = warp_tokens(tokens_prev, flow, sampler)
    return F.cosine_similarity(tokens, warped, dim=1).detach(), valid.detach()
