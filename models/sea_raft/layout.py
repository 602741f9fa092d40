"""The released checkpoint's key names and shapes, spelled out from the architecture.

Written independently of the modules (not read off ``SeaRAFT().state_dict()``) so that tests can
check the model against it. The released ``.pth`` registers the BatchNorm of every shape-changing
block twice, as ``bn3.*`` and ``downsample.1.*``: ``official_layout`` lists both (S 276 keys, M 472);
``model_layout`` is ours, with ``downsample.1.*`` only.
"""

from __future__ import annotations

import torch
from torch import Tensor

from .config import SeaRAFTConfig

Shape = tuple[int, ...]
BN_ALIAS = "bn3"  # the released alias of ``downsample.1``
BN_SUFFIXES = ("weight", "bias", "running_mean", "running_var", "num_batches_tracked")
BUFFER_SUFFIXES = ("running_mean", "running_var", "num_batches_tracked")


def _conv(name: str, out_ch: int, in_ch: int, k: int) -> dict[str, Shape]:
    return {f"{name}.weight": (out_ch, in_ch, k, k), f"{name}.bias": (out_ch,)}


def _bn(name: str, ch: int) -> dict[str, Shape]:
    return {f"{name}.{s}": (() if s == "num_batches_tracked" else (ch,)) for s in BN_SUFFIXES}


def _encoder(prefix: str, config: SeaRAFTConfig, input_dim: int, aliases: bool) -> dict[str, Shape]:
    c = config
    out = {**_conv(f"{prefix}.conv1", c.initial_dim, input_dim, 7), **_bn(f"{prefix}.bn1", c.initial_dim)}
    in_planes = c.initial_dim
    for layer, (planes, stride, blocks) in enumerate(zip(c.block_dims, (1, 2, 2), c.trunk_blocks), start=1):
        for i in range(blocks):
            p = f"{prefix}.layer{layer}.{i}"
            block_in, block_stride = (in_planes, stride) if i == 0 else (planes, 1)
            out |= _conv(f"{p}.conv1", planes, block_in, 3) | _conv(f"{p}.conv2", planes, planes, 3)
            out |= _bn(f"{p}.bn1", planes) | _bn(f"{p}.bn2", planes)
            if block_stride != 1 or block_in != planes:
                if aliases:
                    out |= _bn(f"{p}.{BN_ALIAS}", planes)
                out |= _conv(f"{p}.downsample.0", planes, block_in, 1) | _bn(f"{p}.downsample.1", planes)
        in_planes = planes
    return out | _conv(f"{prefix}.final_conv", c.feature_dim, c.block_dims[2], 1)


def _layout(config: SeaRAFTConfig, aliases: bool) -> dict[str, Shape]:
    d = config.dim
    out = _encoder("cnet", config, 6, aliases)
    out |= _conv("init_conv", 2 * d, 2 * d, 3)
    out |= _conv("upsample_weight.0", 2 * d, d, 3) | _conv("upsample_weight.2", 9 * 64, 2 * d, 1)
    out |= _conv("flow_head.0", 2 * d, d, 3) | _conv("flow_head.2", 6, 2 * d, 3)
    out |= _encoder("fnet", config, 3, aliases)
    e = "update_block.encoder"
    out |= _conv(f"{e}.convc1", 2 * d, config.corr_channels, 1) | _conv(f"{e}.convc2", d + d // 2, 2 * d, 3)
    out |= _conv(f"{e}.convf1", d, 2, 7) | _conv(f"{e}.convf2", d // 2, d, 3)
    out |= _conv(f"{e}.conv", d - 2, 2 * d, 3)
    for i in range(config.num_blocks):
        r, width = f"update_block.refine.{i}", 3 * d
        out[f"{r}.gamma"] = (width,)
        out |= {f"{r}.dwconv.weight": (width, 1, 7, 7), f"{r}.dwconv.bias": (width,)}
        out |= {f"{r}.norm.weight": (width,), f"{r}.norm.bias": (width,)}
        out |= {f"{r}.pwconv1.weight": (4 * d, width), f"{r}.pwconv1.bias": (4 * d,)}
        out |= {f"{r}.pwconv2.weight": (width, 4 * d), f"{r}.pwconv2.bias": (width,)}
        out |= _conv(f"{r}.final", d, width, 1)
    return out


def official_layout(config: SeaRAFTConfig) -> dict[str, Shape]:
    """Names and shapes of the released ``.pth`` for ``config``, both BatchNorm aliases included."""
    return _layout(config, aliases=True)


def model_layout(config: SeaRAFTConfig) -> dict[str, Shape]:
    """Names and shapes of ``SeaRAFT(config).state_dict()``: the official layout less the ``bn3`` aliases."""
    return _layout(config, aliases=False)


def alias_pairs(layout: dict[str, Shape]) -> dict[str, str]:
    """``{bn3 key: downsample.1 key}`` for every aliased BatchNorm entry of ``layout``'s blocks."""
    pairs = {}
    for key in layout:
        if key.endswith(".downsample.1.weight"):
            block = key[: -len(".downsample.1.weight")]
            for s in BN_SUFFIXES:
                pairs[f"{block}.{BN_ALIAS}.{s}"] = f"{block}.downsample.1.{s}"
    return pairs


def parameter_count(config: SeaRAFTConfig) -> int:
    """Trainable parameters (each tensor once, buffers excluded): S 8,883,460; M 19,663,876."""
    total = 0
    for key, shape in model_layout(config).items():
        if key.rsplit(".", 1)[-1] not in BUFFER_SUFFIXES:
            total += int(torch.Size(shape).numel())
    return total


def random_official_state_dict(config: SeaRAFTConfig, seed: int = 0, aliases: bool = True) -> dict[str, Tensor]:
    """Random weights in the released layout (``aliases``: both BN names, holding equal tensors).

    Scaled so that activations stay O(1) through the network and flows stay a few pixels, as with real
    weights: weights ~ N(0, 1/fan_in), biases and BN shifts small, BN scales and running variances around
    1 (residual-branch BN scales ~0.3), layer scales O(0.5) so the refinement blocks matter, flow-head
    output scaled by 0.3. For parity tests and random-weight exports only.
    """
    g = torch.Generator().manual_seed(seed)
    layout = model_layout(config)
    out: dict[str, Tensor] = {}
    for key, shape in layout.items():
        kind = key.rsplit(".", 1)[-1]
        if kind == "num_batches_tracked":
            out[key] = torch.randint(0, 10_000, (), generator=g, dtype=torch.int64)
        elif kind == "running_var":
            out[key] = torch.rand(shape, generator=g) * 1.5 + 0.5
        elif kind == "running_mean":
            out[key] = torch.randn(shape, generator=g) * 0.2
        elif kind == "gamma":
            out[key] = torch.randn(shape, generator=g) * 0.5
        elif len(shape) >= 2:
            fan_in = int(torch.Size(shape[1:]).numel())
            out[key] = torch.randn(shape, generator=g) / fan_in**0.5
        elif kind == "weight":  # BatchNorm / LayerNorm scale
            out[key] = 1.0 + 0.2 * torch.randn(shape, generator=g)
        else:  # biases
            out[key] = 0.1 * torch.randn(shape, generator=g)
        if key.endswith(".bn2.weight"):  # a small residual branch keeps the deep (M) trunk's features O(1)
            out[key] *= 0.3
        if key.startswith("flow_head.2."):  # flow steps of a few pixels, so lookups land mostly inside
            out[key] *= 0.3
    if aliases:
        official = official_layout(config)
        pairs = alias_pairs(official)
        out = {key: out[pairs.get(key, key)].clone() for key in official}
    return out
