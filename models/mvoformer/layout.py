"""Names and shapes of the official MVOFormer checkpoint (`model_state` of `MVOFormer.pth`).

Written from the official module tree (github.com/Sun-Shun/MVOFormer `Network/Model/*.py`), in its
registration order, independently of our modules: tests build random state dicts in this layout and
load them through `checkpoint.load_mvoformer_state`. At the official widths it has 803 keys; with the
212 DINOv3 ViT-S+ keys (`dinov3.dinov3.*`, supplied by the caller) the 1015 of `MVOFormer.pth`.

What the official code registers beyond what it computes with: the motion-semantic block six times
(same module), the reference-point MLPs twice (`delta_ref_point`, unused), decoder `norm1` (unused),
one head clone more than decoder layers (unused). The official builder creates the semantic block and
`cross_attn_feature` in the flow-only model too (`ctx_dim` defaults to 384), hence `semantic_block`.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor

from mvoformer.models.mvoformer.config import MVOFormerConfig

Layout = dict[str, tuple[int, ...]]
DINOV3_PREFIX = "dinov3.dinov3."


def semantic_block_prefixes(config: MVOFormerConfig) -> list[str]:
    """The six (for 3 layers) prefixes under which the official model stores the one semantic block."""
    n = config.decoder_layers
    return ([f"fp_transformer.decoder.layers.{i}.uncertainty_module." for i in range(n)]
            + [f"fp_transformer.decoder.uncertainty_module.{i}." for i in range(n)])


def _linear(out: Layout, name: str, n_out: int, n_in: int) -> None:
    out[f"{name}.weight"] = (n_out, n_in)
    out[f"{name}.bias"] = (n_out,)


def _norm(out: Layout, name: str, n: int) -> None:
    out[f"{name}.weight"] = (n,)
    out[f"{name}.bias"] = (n,)


def _frozen_bn(out: Layout, name: str, n: int) -> None:
    for buffer in ("weight", "bias", "running_mean", "running_var"):
        out[f"{name}.{buffer}"] = (n,)


def _batch_norm(out: Layout, name: str, n: int) -> None:
    _frozen_bn(out, name, n)
    out[f"{name}.num_batches_tracked"] = ()


def _msda(out: Layout, name: str, c: MVOFormerConfig) -> None:
    d, hlp = c.hidden_dim, c.num_heads * c.num_levels * c.num_points
    _linear(out, f"{name}.sampling_offsets", hlp * 2, d)
    _linear(out, f"{name}.attention_weights", hlp, d)
    _linear(out, f"{name}.value_proj", d, d)
    _linear(out, f"{name}.output_proj", d, d)


def _semantic_block(out: Layout, p: str, c: MVOFormerConfig) -> None:
    t, d = c.token_dim, c.hidden_dim
    _linear(out, f"{p}cross_attn_uncert.to_q", t, t)
    _linear(out, f"{p}cross_attn_uncert.to_kv", 2 * t, d)
    _linear(out, f"{p}cross_attn_uncert.to_out", t, t)
    _norm(out, f"{p}norm_uncert", t)
    _linear(out, f"{p}ffn.mlp.0", c.token_ffn_dim, t)
    _linear(out, f"{p}ffn.mlp.2", t, c.token_ffn_dim)
    _norm(out, f"{p}norm_ffn", t)
    b = f"{p}temporal.temporal_block.0."
    out[f"{b}conv1.weight"] = (t, 2 * t, 1, 1)
    _batch_norm(out, f"{b}bn1", t)
    out[f"{b}conv2.weight"] = (t, t, 3, 3)
    _batch_norm(out, f"{b}bn2", t)
    out[f"{b}conv3.weight"] = (t, t, 1, 1)
    _batch_norm(out, f"{b}bn3", t)
    out[f"{b}downsample.0.weight"] = (t, 2 * t, 1, 1)
    _batch_norm(out, f"{b}downsample.1", t)
    out[f"{p}mask.weight"] = (1, t, 1, 1)
    out[f"{p}mask.bias"] = (1,)
    _batch_norm(out, f"{p}bn", t)


def _delta_ref_point(out: Layout, p: str, d: int) -> None:
    _linear(out, f"{p}layers.0", d, d)
    _linear(out, f"{p}layers.1", d, d)
    _linear(out, f"{p}layers.2", 3, d)


def _resnet(out: Layout, p: str, c: MVOFormerConfig) -> None:
    w = c.resnet_width
    out[f"{p}conv1.weight"] = (w, 4, 7, 7)
    _frozen_bn(out, f"{p}bn1", w)
    channels = w
    for stage, blocks in enumerate(c.resnet_depths):
        width = w * 2**stage
        for block in range(blocks):
            b = f"{p}layer{stage + 1}.{block}."
            out[f"{b}conv1.weight"] = (width, channels, 1, 1)
            _frozen_bn(out, f"{b}bn1", width)
            out[f"{b}conv2.weight"] = (width, width, 3, 3)
            _frozen_bn(out, f"{b}bn2", width)
            out[f"{b}conv3.weight"] = (4 * width, width, 1, 1)
            _frozen_bn(out, f"{b}bn3", 4 * width)
            if block == 0:  # every stage's first block changes width (and stride from stage 2 on)
                out[f"{b}downsample.0.weight"] = (4 * width, channels, 1, 1)
                _frozen_bn(out, f"{b}downsample.1", 4 * width)
            channels = 4 * width


def official_layout(config: MVOFormerConfig, dinov3_layout: Mapping[str, tuple[int, ...]] | None = None,
                    semantic_block: bool = True) -> Layout:
    """Official key -> shape, in the official state_dict order.

    dinov3_layout: the DINOv3 backbone's own keys and shapes (e.g. from the DINOv3 module's
    state_dict), placed first under `dinov3.dinov3.`; None leaves the DINO keys out (the caller's part).
    semantic_block: include the six semantic-block copies and `cross_attn_feature` (the official code
    registers them in both configurations; a flow-only file may lack them).
    """
    c, d, n = config, config.hidden_dim, config.decoder_layers
    out: Layout = {}
    for key, shape in (dinov3_layout or {}).items():
        out[DINOV3_PREFIX + key] = tuple(shape)
    out["fp_transformer.level_embed"] = (c.num_levels, d)
    for i in range(c.encoder_layers):
        p = f"fp_transformer.encoder.layers.{i}."
        _msda(out, f"{p}self_attn", c)
        _norm(out, f"{p}norm1", d)
        _linear(out, f"{p}linear1", c.encoder_ffn_dim, d)
        _linear(out, f"{p}linear2", d, c.encoder_ffn_dim)
        _norm(out, f"{p}norm2", d)
    for i in range(n):
        p = f"fp_transformer.decoder.layers.{i}."
        _msda(out, f"{p}cross_attn", c)
        _norm(out, f"{p}norm1", d)
        if semantic_block:
            _linear(out, f"{p}cross_attn_feature.to_q", d, d)
            _linear(out, f"{p}cross_attn_feature.to_kv", 2 * d, c.token_dim)
            _linear(out, f"{p}cross_attn_feature.to_out", d, d)
        _norm(out, f"{p}norm_feature", d)
        _linear(out, f"{p}self_attn.to_qkv", 3 * d, d)
        out[f"{p}self_attn.q_rms_norm.gamma"] = (c.num_heads, c.head_dim)
        out[f"{p}self_attn.k_rms_norm.gamma"] = (c.num_heads, c.head_dim)
        _linear(out, f"{p}self_attn.to_out", d, d)
        _norm(out, f"{p}norm2", d)
        _linear(out, f"{p}ffn.mlp.0", c.decoder_ffn_dim, d)
        _linear(out, f"{p}ffn.mlp.2", d, c.decoder_ffn_dim)
        _norm(out, f"{p}norm3", d)
        if semantic_block:
            _semantic_block(out, f"{p}uncertainty_module.", c)
    if semantic_block:
        for i in range(n):
            _semantic_block(out, f"fp_transformer.decoder.uncertainty_module.{i}.", c)
    for i in range(n + 1):
        _delta_ref_point(out, f"fp_transformer.decoder.delta_ref_point.{i}.", d)
    _linear(out, "fp_transformer.reference_points", 2, d)
    for i in range(n + 1):
        _delta_ref_point(out, f"delta_ref_point.{i}.", d)
    out["query_embed.weight"] = (c.num_queries, 2 * d)
    in_channels = list(c.resnet_channels) + [c.resnet_channels[-1]] + [d] * (c.num_levels - 4)
    for level in range(c.num_levels):
        kernel = 1 if level < 3 else 3
        out[f"input_proj.{level}.0.weight"] = (d, in_channels[level], kernel, kernel)
        out[f"input_proj.{level}.0.bias"] = (d,)
        _norm(out, f"input_proj.{level}.1", d)
    _resnet(out, "backbone.0.body.", c)
    half, flat = d // 2, d // 2 * c.num_queries
    for i in range(n + 1):
        out[f"head.conv1d_layer.{i}.weight"] = (half, d, 3)
        out[f"head.conv1d_layer.{i}.bias"] = (half,)
    for mlp in ("MLP_trans", "MLP_rot"):
        for i in range(n + 1):
            _linear(out, f"head.{mlp}.{i}.0.0", c.head_dims[0], flat)
            _linear(out, f"head.{mlp}.{i}.1.0", c.head_dims[1], c.head_dims[0])
            _linear(out, f"head.{mlp}.{i}.2", 3, c.head_dims[1])
    return out


def _random_tensor(key: str, shape: tuple[int, ...], g: torch.Generator) -> Tensor:
    if key.endswith("num_batches_tracked"):
        return torch.randint(0, 1000, (), generator=g, dtype=torch.int64)
    if key.endswith("running_var"):
        return torch.rand(shape, generator=g) + 0.5
    x = torch.randn(shape, generator=g)
    if key.endswith(("level_embed", "query_embed.weight")):
        return x
    if key.endswith("gamma") or (key.endswith("weight") and len(shape) == 1):  # norm scales
        return 1 + 0.1 * x
    if len(shape) <= 1:  # biases, running means
        return 0.1 * x
    fan_in = 1
    for s in shape[1:]:
        fan_in *= s
    return x / fan_in**0.5  # unit-variance activations through a random deep net


def random_official_state(config: MVOFormerConfig, seed: int = 0,
                          dinov3_layout: Mapping[str, tuple[int, ...]] | None = None,
                          semantic_block: bool = True) -> dict[str, Tensor]:
    """Random tensors in `official_layout`, aliased as the official model aliases them.

    The six semantic-block copies hold equal tensors and `fp_transformer.decoder.delta_ref_point.*`
    equals `delta_ref_point.*`. Scales keep a random full-size network numerically tame (norm scales
    near 1, weights ~ N(0, 1 / fan_in), running variances in [0.5, 1.5]).
    """
    g = torch.Generator().manual_seed(seed)
    layout = official_layout(config, dinov3_layout, semantic_block)
    state = {key: _random_tensor(key, shape, g) for key, shape in layout.items()}
    first, *others = semantic_block_prefixes(config)
    aliases = [(prefix, first) for prefix in others]
    aliases.append(("delta_ref_point.", "fp_transformer.decoder.delta_ref_point."))
    for key in state:
        for alias, source in aliases:
            if key.startswith(alias) and source + key[len(alias):] in state:
                state[key] = state[source + key[len(alias):]].clone()
    return state
