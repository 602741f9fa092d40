"""Presets, the FFN width rule, parameter and key counts against the spec (mvoformer.md section 9)."""

from dataclasses import replace

import pytest

torch = pytest.importorskip("torch")

from mvoformer.models.dinov3 import (VITS16, VITS16PLUS, DINOv3Config, DINOv3ViT, FFNKind,  # noqa: E402
                                     official_layout, preset, random_state_dict)


def build_on_meta(config: DINOv3Config) -> DINOv3ViT:
    with torch.device("meta"):  # shapes only: no memory, no time
        return DINOv3ViT(config)


@pytest.mark.parametrize("config,params,keys", [(VITS16, 21_601_152, 188), (VITS16PLUS, 28_697_472, 212)])
def test_parameter_and_key_counts_match_the_released_files(config, params, keys):
    model = build_on_meta(config)
    assert sum(p.numel() for p in model.parameters()) == params
    assert len(model.state_dict()) == keys
    assert len(official_layout(config)) == keys


@pytest.mark.parametrize("config", [VITS16, VITS16PLUS, replace(VITS16, n_storage_tokens=0, depth=2),
                                    replace(VITS16PLUS, ffn_bias=False, proj_bias=False, depth=1)])
def test_model_state_dict_is_the_official_layout_in_order(config):
    state = build_on_meta(config).state_dict()
    layout = official_layout(config)
    assert list(state) == list(layout)
    assert {k: tuple(v.shape) for k, v in state.items()} == layout


def test_spec_shapes_of_named_keys():
    vits, plus = official_layout(VITS16), official_layout(VITS16PLUS)
    assert vits["cls_token"] == (1, 1, 384) and vits["storage_tokens"] == (1, 4, 384)
    assert vits["mask_token"] == (1, 384) and vits["patch_embed.proj.weight"] == (384, 3, 16, 16)
    assert vits["rope_embed.periods"] == (16,) and vits["blocks.11.attn.qkv.weight"] == (1152, 384)
    assert vits["blocks.0.attn.qkv.bias_mask"] == (1152,)
    assert vits["blocks.0.mlp.fc1.weight"] == (1536, 384) and vits["blocks.0.mlp.fc2.weight"] == (384, 1536)
    assert plus["blocks.0.mlp.w1.weight"] == plus["blocks.0.mlp.w2.weight"] == (1536, 384)
    assert plus["blocks.0.mlp.w3.weight"] == (384, 1536)
    assert not any(".fc1." in k for k in plus) and not any(".w1." in k for k in vits)


def test_presets_hold_the_hub_arguments():
    for config in (VITS16, VITS16PLUS):
        assert (config.patch_size, config.embed_dim, config.depth, config.num_heads) == (16, 384, 12, 6)
        assert config.head_dim == 64
        assert (config.n_storage_tokens, config.norm_eps, config.layerscale_init) == (4, 1e-5, 1e-5)
        assert (config.rope_base, config.rope_rescale) == (100.0, 2.0)
        assert config.rope_shift is None and config.rope_jitter is None
        assert config.qkv_bias and config.mask_k_bias and config.rope_dtype == "float32"
    assert VITS16.ffn is FFNKind.MLP and VITS16PLUS.ffn is FFNKind.SWIGLU
    assert preset("vits16plus") is VITS16PLUS
    with pytest.raises(ValueError, match="unknown DINOv3 preset 'vitb16'"):
        preset("vitb16")


@pytest.mark.parametrize("ffn,ratio,dim,align,hidden", [
    ("mlp", 4.0, 384, 8, 1536),  # ViT-S
    ("swiglu", 6.0, 384, 8, 1536),  # ViT-S+: int(2304 * 2 / 3) = 1536, already aligned
    ("swiglu", 4.0, 384, 8, 1024),  # two thirds of 1536
    ("swiglu", 4.0, 100, 8, 272),  # int(400 * 2 / 3) = 266 -> next multiple of 8
    ("swiglu", 4.0, 100, 64, 320),  # 266 -> next multiple of 64
])
def test_ffn_hidden_follows_the_official_rule(ffn, ratio, dim, align, hidden):
    config = DINOv3Config(embed_dim=dim, num_heads=1, ffn=ffn, ffn_ratio=ratio, swiglu_align=align)
    assert config.ffn_hidden == hidden


@pytest.mark.parametrize("changes,message", [
    ({"embed_dim": 66, "num_heads": 2}, "multiple of 4 \\* num_heads"),
    ({"depth": 0}, "depth must be >= 1"),
    ({"rope_dtype": "float64"}, "rope_dtype must be one of"),
    ({"qkv_bias": False}, "mask_k_bias needs qkv_bias"),
    ({"rope_rescale": 0.5}, "rope_rescale must be >= 1"),
    ({"ffn": "gelu"}, "'gelu' is not a valid FFNKind"),
])
def test_invalid_configs_are_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        replace(VITS16, **changes)


def test_random_state_dict_is_reproducible_and_in_layout():
    config = replace(VITS16PLUS, embed_dim=32, depth=2, num_heads=2)
    a, b, c = random_state_dict(config, 0), random_state_dict(config, 0), random_state_dict(config, 1)
    assert {k: tuple(v.shape) for k, v in a.items()} == official_layout(config)
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not torch.equal(a["blocks.0.attn.qkv.weight"], c["blocks.0.attn.qkv.weight"])
    assert torch.equal(a["blocks.1.attn.qkv.bias_mask"], torch.tensor([1.0] * 32 + [0.0] * 32 + [1.0] * 32))
    assert a["blocks.0.ls1.gamma"].min() >= 0.25 and a["blocks.0.ls1.gamma"].max() <= 0.75
