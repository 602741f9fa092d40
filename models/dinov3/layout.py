"""The key layout of Meta's released DINOv3 ``.pth`` files, and random state dicts in that layout.

Meta's ViT-S/16 file has 188 keys, ViT-S+/16 212 (``dinov3_vits16_pretrain_lvd1689m-08c60483.pth``,
``dinov3_vits16plus_pretrain_lvd1689m-4057cbaa.pth``), in ``DinoVisionTransformer.state_dict()`` order:
the model's own parameters, then patch_embed, rope_embed, blocks, norm. The weights themselves cannot be
downloaded here, so loaders and parity checks run on random tensors of exactly these names and shapes.
"""

from __future__ import annotations

import torch
from torch import Tensor

from .config import DINOv3Config, FFNKind
from .layers import k_bias_mask
from .rope import TORCH_DTYPES, rope_periods


def official_layout(config: DINOv3Config) -> dict[str, tuple[int, ...]]:
    """Key -> shape of the released state dict for ``config``, in the official order."""
    c, hidden = config.embed_dim, config.ffn_hidden
    layout: dict[str, tuple[int, ...]] = {"cls_token": (1, 1, c)}
    if config.n_storage_tokens:
        layout["storage_tokens"] = (1, config.n_storage_tokens, c)
    layout["mask_token"] = (1, c)
    layout["patch_embed.proj.weight"] = (c, config.in_chans, config.patch_size, config.patch_size)
    layout["patch_embed.proj.bias"] = (c,)
    layout["rope_embed.periods"] = (config.head_dim // 4,)
    if config.ffn is FFNKind.MLP:
        ffn = [("fc1", hidden, c), ("fc2", c, hidden)]
    else:
        ffn = [("w1", hidden, c), ("w2", hidden, c), ("w3", c, hidden)]
    for i in range(config.depth):
        b = f"blocks.{i}."
        layout[b + "norm1.weight"] = layout[b + "norm1.bias"] = (c,)
        layout[b + "attn.qkv.weight"] = (3 * c, c)
        if config.qkv_bias:
            layout[b + "attn.qkv.bias"] = (3 * c,)
        if config.mask_k_bias:
            layout[b + "attn.qkv.bias_mask"] = (3 * c,)
        layout[b + "attn.proj.weight"] = (c, c)
        if config.proj_bias:
            layout[b + "attn.proj.bias"] = (c,)
        layout[b + "ls1.gamma"] = (c,)
        layout[b + "norm2.weight"] = layout[b + "norm2.bias"] = (c,)
        for name, out_features, in_features in ffn:
            layout[b + f"mlp.{name}.weight"] = (out_features, in_features)
            if config.ffn_bias:
                layout[b + f"mlp.{name}.bias"] = (out_features,)
        layout[b + "ls2.gamma"] = (c,)
    layout["norm.weight"] = layout["norm.bias"] = (c,)
    return layout


def random_state_dict(config: DINOv3Config, seed: int = 0) -> dict[str, Tensor]:
    """A state dict in the official layout with lively random values, reproducible from ``seed``.

    Unlike a fresh initialisation (LayerScale 1e-5, which makes every block nearly the identity), every
    branch contributes: weights N(0, 1/fan_in), biases and tokens of order 0.1-1, LayerScale gammas in
    [0.25, 0.75]. ``bias_mask`` and ``periods`` hold their true values.
    """
    gen = torch.Generator().manual_seed(seed)
    state: dict[str, Tensor] = {}
    for key, shape in official_layout(config).items():
        if key.endswith("bias_mask"):
            value = k_bias_mask(shape[0])
        elif key == "rope_embed.periods":
            value = rope_periods(config.head_dim, config.rope_base, TORCH_DTYPES[config.rope_dtype])
        elif key.endswith("gamma"):
            value = 0.25 + 0.5 * torch.rand(shape, generator=gen)
        elif _module_name(key).startswith("norm") and key.endswith("weight"):  # LayerNorm gains
            value = 1.0 + 0.1 * torch.randn(shape, generator=gen)
        elif len(shape) >= 2 and key.endswith("weight"):
            fan_in = int(torch.tensor(shape[1:]).prod())
            value = torch.randn(shape, generator=gen) / fan_in ** 0.5
        elif key.endswith("bias"):
            value = 0.1 * torch.randn(shape, generator=gen)
        else:  # cls, storage and mask tokens
            value = torch.randn(shape, generator=gen)
        state[key] = value
    return state


def _module_name(key: str) -> str:
    """'blocks.3.norm1.weight' -> 'norm1'."""
    parts = key.split(".")
    return parts[-2] if len(parts) > 1 else ""
