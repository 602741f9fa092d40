"""Multi-scale deformable attention (Deformable DETR) in plain PyTorch, with two samplers.

`Sampler.GRID` samples each level with `F.grid_sample` (bilinear, zeros, align_corners=False), the
Deformable-DETR reference core and the semantics of its CUDA kernel. `Sampler.GATHER` computes the
same taps for all levels at once and reads them with one flat gather, so the exported graph holds no
GridSample (docs/export.md: accelerators mishandle it). Both give the same numbers to
float rounding. Spatial shapes are static Python ints: the graph is valid at its traced size.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from mvoformer.models.sampling import Sampler, bilinear_taps, unnormalize

Shapes = tuple[tuple[int, int], ...]


def sample_levels_grid(value: Tensor, shapes: Shapes, locations: Tensor, weights: Tensor) -> Tensor:
    """Attention-weighted bilinear samples, one grid_sample per level.

    value (B, S, M, D) with S = sum(h * w) in level order; locations (B, Lq, M, L, P, 2) in [0, 1]
    (x, y); weights (B, Lq, M, L, P). Returns (B, Lq, M * D).
    """
    b, _, m, d = value.shape
    _, lq, _, levels, points, _ = locations.shape
    grids = 2 * locations - 1
    per_level = value.split([h * w for h, w in shapes], dim=1)
    samples = []
    for level, (h, w) in enumerate(shapes):
        v = per_level[level].flatten(2).transpose(1, 2).reshape(b * m, d, h, w)  # (B*M, D, h, w)
        g = grids[:, :, :, level].transpose(1, 2).flatten(0, 1)  # (B*M, Lq, P, 2)
        samples.append(F.grid_sample(v, g, mode="bilinear", padding_mode="zeros", align_corners=False))
    sampled = torch.stack(samples, dim=-2).flatten(-2)  # (B*M, D, Lq, L*P)
    w = weights.transpose(1, 2).reshape(b * m, 1, lq, levels * points)
    out = (sampled * w).sum(-1).view(b, m * d, lq)
    return out.transpose(1, 2)


def sample_levels_gather(value: Tensor, shapes: Shapes, locations: Tensor, weights: Tensor) -> Tensor:
    """Same contract as `sample_levels_grid`, from one Gather over all levels and heads."""
    b, s, m, d = value.shape
    _, lq, _, levels, points, _ = locations.shape
    grids = 2 * locations - 1
    indices, taps = [], []
    start = 0
    for level, (h, w) in enumerate(shapes):
        x = unnormalize(grids[:, :, :, level, :, 0], w, align_corners=False)  # (B, Lq, M, P)
        y = unnormalize(grids[:, :, :, level, :, 1], h, align_corners=False)
        index, tap = bilinear_taps(x, y, h, w)  # (B, Lq, M, P, 4)
        indices.append(index + start)
        taps.append(tap)
        start += h * w
    index = torch.stack(indices, dim=3)  # (B, Lq, M, L, P, 4), into the level-concatenated axis S
    tap = torch.stack(taps, dim=3) * weights.unsqueeze(-1)  # (B, Lq, M, L, P, 4)
    # Rows of a (B*M*S, D) table: row = (b * M + m) * S + s. Integer arithmetic stays int64.
    table = value.permute(0, 2, 1, 3).reshape(b * m * s, d)
    head_row = (torch.arange(b, device=value.device).view(b, 1) * m
                + torch.arange(m, device=value.device).view(1, m)) * s  # (B, M)
    rows = index + head_row.view(b, 1, m, 1, 1, 1)
    taps_per_query = levels * points * 4
    # index_select exports as Gather(axis=0); advanced indexing would become GatherND.
    gathered = table.index_select(0, rows.reshape(-1)).view(b, lq, m, taps_per_query, d)
    out = (gathered * tap.view(b, lq, m, taps_per_query, 1)).sum(3)  # (B, Lq, M, D)
    return out.reshape(b, lq, m * d)


class MSDeformAttn(nn.Module):
    """Deformable attention over a flattened multi-scale memory.

    forward: query (B, Lq, C), reference_points (B, Lq, L, 2) normalised (x, y) in [0, 1],
    memory (B, S, C) with S = sum(h * w) over `shapes` = ((h0, w0), ...) -> (B, Lq, C).
    Parameter names are Deformable DETR's (sampling_offsets, attention_weights, value_proj, output_proj).
    """

    def __init__(self, dim: int, num_levels: int, num_heads: int, num_points: int,
                 sampler: Sampler = Sampler.GRID) -> None:
        super().__init__()
        if dim % num_heads:
            raise ValueError(f"MSDeformAttn: dim {dim} is not divisible by num_heads {num_heads}")
        self.num_levels, self.num_heads, self.num_points = num_levels, num_heads, num_points
        self.sampler = Sampler(sampler)
        self.sampling_offsets = nn.Linear(dim, num_heads * num_levels * num_points * 2)
        self.attention_weights = nn.Linear(dim, num_heads * num_levels * num_points)
        self.value_proj = nn.Linear(dim, dim)
        self.output_proj = nn.Linear(dim, dim)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Deformable DETR's init: offsets start on a square of directions, radius = point index."""
        nn.init.zeros_(self.sampling_offsets.weight)
        thetas = torch.arange(self.num_heads, dtype=torch.float32) * (2.0 * math.pi / self.num_heads)
        grid = torch.stack([thetas.cos(), thetas.sin()], -1)
        grid = grid / grid.abs().max(-1, keepdim=True)[0]
        grid = grid.view(self.num_heads, 1, 1, 2).repeat(1, self.num_levels, self.num_points, 1)
        grid = grid * torch.arange(1, self.num_points + 1, dtype=torch.float32).view(1, 1, -1, 1)
        with torch.no_grad():
            self.sampling_offsets.bias.copy_(grid.view(-1))
        nn.init.zeros_(self.attention_weights.weight)
        nn.init.zeros_(self.attention_weights.bias)
        nn.init.xavier_uniform_(self.value_proj.weight)
        nn.init.zeros_(self.value_proj.bias)
        nn.init.xavier_uniform_(self.output_proj.weight)
        nn.init.zeros_(self.output_proj.bias)

    def forward(self, query: Tensor, reference_points: Tensor, memory: Tensor, shapes: Shapes) -> Tensor:
        b, lq, c = query.shape
        s = memory.shape[1]
        if s != sum(h * w for h, w in shapes) or len(shapes) != self.num_levels:
            raise ValueError(f"MSDeformAttn: memory length {s} does not match {self.num_levels} level shapes {shapes}")
        heads, levels, points = self.num_heads, self.num_levels, self.num_points
        value = self.value_proj(memory).view(b, s, heads, c // heads)
        offsets = self.sampling_offsets(query).view(b, lq, heads, levels, points, 2)
        weights = self.attention_weights(query).view(b, lq, heads, levels * points)
        weights = F.softmax(weights, -1).view(b, lq, heads, levels, points)
        # Offsets are in pixels of each level: divide by (w, h).
        normalizer = torch.tensor([[w, h] for h, w in shapes], dtype=query.dtype, device=query.device)
        locations = reference_points[:, :, None, :, None, :] + offsets / normalizer[None, None, None, :, None, :]
        sample = sample_levels_grid if self.sampler is Sampler.GRID else sample_levels_gather
        return self.output_proj(sample(value, shapes, locations, weights))
