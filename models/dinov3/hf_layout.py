"""Hugging Face ``DINOv3ViTModel`` state dicts -> Meta's layout.

Names from huggingface/transformers ``models/dinov3_vit/modeling_dinov3_vit.py`` and the converter that
produced the hub files (``convert_dinov3_vit_to_hf.py``: ``ORIGINAL_TO_CONVERTED_KEY_MAPPING``, ``split_qkv``):
``embeddings.{cls_token, mask_token (1, 1, C), register_tokens, patch_embeddings.*}``,
``layer.{i}.{norm1, norm2, attention.{q,k,v,o}_proj, layer_scale{1,2}.lambda1}``,
``layer.{i}.mlp.{up_proj, down_proj}`` (GELU MLP: fc1, fc2) or ``{gate_proj, up_proj, down_proj}``
(SwiGLU: w1, w2, w3), ``norm``. The converter drops ``bias_mask`` and the K bias (it is masked to zero)
and the RoPE periods (HF recomputes ``inv_freq``), so those are rebuilt here.
"""

from __future__ import annotations

import re

import torch
from torch import Tensor

from .layers import k_bias_mask
from .rope import rope_periods

# Every released DINOv3 ViT has 64-wide heads and RoPE base 100: the periods follow from the width alone.
RELEASED_HEAD_DIM = 64
RELEASED_ROPE_BASE = 100.0

# HF module -> Meta's, each naming a module and everything below it. Outside the blocks:
_TOP = {"embeddings.cls_token": "cls_token", "embeddings.register_tokens": "storage_tokens",
        "embeddings.patch_embeddings": "patch_embed.proj"}
# Inside block i (layer.{i}. -> blocks.{i}.), the q/k/v projections aside (merged into one qkv):
_BLOCK = {"norm1": "norm1", "norm2": "norm2", "attention.o_proj": "attn.proj",
          "layer_scale1.lambda1": "ls1.gamma", "layer_scale2.lambda1": "ls2.gamma"}
_MLP = {"mlp.up_proj": "mlp.fc1", "mlp.down_proj": "mlp.fc2"}
_SWIGLU = {"mlp.gate_proj": "mlp.w1", "mlp.up_proj": "mlp.w2", "mlp.down_proj": "mlp.w3"}


def is_hf_layout(state: dict[str, Tensor]) -> bool:
    return any(k.startswith(("embeddings.patch_embeddings", "layer.0.attention.q_proj")) for k in state)


def from_hf(state: dict[str, Tensor], head_dim: int = RELEASED_HEAD_DIM,
            rope_base: float = RELEASED_ROPE_BASE) -> dict[str, Tensor]:
    """The Meta-layout equivalent of an HF state dict. Keys it does not know pass through unchanged,
    so that the strict layout check names them."""
    out: dict[str, Tensor] = {}
    blocks = sorted({int(m.group(1)) for k in state if (m := re.match(r"^layer\.(\d+)\.", k))})
    block_parts = {**_BLOCK, **(_SWIGLU if any(".mlp.gate_proj." in k for k in state) else _MLP)}
    consumed: set[str] = set()
    for i in blocks:
        consumed |= _merge_qkv(state, i, out)
    for key, value in state.items():
        if key in consumed:
            continue
        if key == "embeddings.mask_token":
            out["mask_token"] = value.reshape(1, -1)  # HF (1, 1, C), Meta (1, C)
            continue
        out[_meta_name(key, block_parts)] = value
    if "patch_embed.proj.weight" in out and "rope_embed.periods" not in out:
        out["rope_embed.periods"] = rope_periods(head_dim, rope_base)
    return out


def _meta_name(key: str, block_parts: dict[str, str]) -> str:
    """Meta's name of an HF key outside the q/k/v projections: the module it lies in (or is) renamed,
    inside a block or at the top level; a key in no known module unchanged."""
    block = re.match(r"^layer\.(\d+)\.", key)
    modules, head, name = (block_parts, f"blocks.{block.group(1)}.", key[block.end():]) if block else (_TOP, "", key)
    for hf, meta in modules.items():
        if name == hf or name.startswith(hf + "."):
            return head + meta + name[len(hf):]
    return key


def _merge_qkv(state: dict[str, Tensor], i: int, out: dict[str, Tensor]) -> set[str]:
    """q/k/v projections of block i -> one qkv Linear with the K third of the bias masked."""
    prefix = f"layer.{i}.attention."
    names = {part: f"{prefix}{part}_proj" for part in "qkv"}
    if not all(f"{n}.weight" in state for n in names.values()):
        return set()  # left to the layout check, which reports the qkv keys as missing
    weights = [state[f"{names[p]}.weight"] for p in "qkv"]
    out[f"blocks.{i}.attn.qkv.weight"] = torch.cat(weights, dim=0)  # (3C, C)
    consumed = {f"{n}.weight" for n in names.values()}
    if f"{names['q']}.bias" in state and f"{names['v']}.bias" in state:
        q_bias, v_bias = state[f"{names['q']}.bias"], state[f"{names['v']}.bias"]
        k_bias = state.get(f"{names['k']}.bias", torch.zeros_like(q_bias))  # masked out either way
        bias = torch.cat((q_bias, k_bias, v_bias))  # (3C,)
        out[f"blocks.{i}.attn.qkv.bias"] = bias
        out[f"blocks.{i}.attn.qkv.bias_mask"] = k_bias_mask(bias.shape[0])
        consumed |= {f"{n}.bias" for n in names.values()}
    return consumed
