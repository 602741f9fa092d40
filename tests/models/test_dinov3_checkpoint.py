"""Strict loading: Meta's .pth layout, the copy nested in MVOFormer.pth, the HF layout, and clear refusals."""

from dataclasses import replace

import pytest

torch = pytest.importorskip("torch")
save_file = pytest.importorskip("safetensors.torch").save_file

from mvoformer.models.dinov3 import (VITS16, VITS16PLUS, CheckpointError, detect_variant,  # noqa: E402
                                     extract_dinov3, load_dinov3, official_layout, random_state_dict, remap_dinov3)
from mvoformer.models.dinov3.layers import k_bias_mask  # noqa: E402

TINY = replace(VITS16, name="tiny", embed_dim=64, depth=2, num_heads=2)
TINY_PLUS = replace(VITS16PLUS, name="tiny_plus", embed_dim=64, depth=2, num_heads=2)


def zeros_state(config):
    """Full-size layout without random numbers (fast): zeros, true bias masks."""
    return {k: k_bias_mask(s[0]) if k.endswith("bias_mask") else torch.zeros(s)
            for k, s in official_layout(config).items()}


def to_hf(state, config):
    """Meta -> HF names, written from transformers' modeling_dinov3_vit.py (inverse of what we accept)."""
    c, gated = config.embed_dim, any(".mlp.w1." in k for k in state)
    mlp = {"w1": "gate_proj", "w2": "up_proj", "w3": "down_proj"} if gated else {"fc1": "up_proj", "fc2": "down_proj"}
    hf = {"embeddings.cls_token": state["cls_token"], "embeddings.mask_token": state["mask_token"][:, None],
          "embeddings.register_tokens": state["storage_tokens"],
          "embeddings.patch_embeddings.weight": state["patch_embed.proj.weight"],
          "embeddings.patch_embeddings.bias": state["patch_embed.proj.bias"],
          "norm.weight": state["norm.weight"], "norm.bias": state["norm.bias"]}
    for i in range(config.depth):
        b, L = f"blocks.{i}.", f"layer.{i}."
        for n in ("norm1", "norm2"):
            hf[L + n + ".weight"], hf[L + n + ".bias"] = state[b + n + ".weight"], state[b + n + ".bias"]
        q, k, v = state[b + "attn.qkv.weight"].split(c)
        qb, _, vb = state[b + "attn.qkv.bias"].split(c)
        hf.update({L + "attention.q_proj.weight": q, L + "attention.k_proj.weight": k, L + "attention.v_proj.weight": v,
                   L + "attention.q_proj.bias": qb, L + "attention.v_proj.bias": vb,
                   L + "attention.o_proj.weight": state[b + "attn.proj.weight"],
                   L + "attention.o_proj.bias": state[b + "attn.proj.bias"],
                   L + "layer_scale1.lambda1": state[b + "ls1.gamma"],
                   L + "layer_scale2.lambda1": state[b + "ls2.gamma"]})
        for ours, theirs in mlp.items():
            for kind in ("weight", "bias"):
                hf[f"{L}mlp.{theirs}.{kind}"] = state[f"{b}mlp.{ours}.{kind}"]
    return hf


def assert_loaded(model, state):
    loaded = model.state_dict()
    assert list(loaded) == list(state)
    assert all(torch.equal(loaded[k], state[k]) for k in state)


@pytest.mark.parametrize("config,variant", [(VITS16, "vits16"), (VITS16PLUS, "vits16plus")])
def test_released_layout_loads_strictly_and_names_its_variant(config, variant):
    state = zeros_state(config)
    assert detect_variant(state) == variant
    model = load_dinov3({"module." + k: v for k, v in state.items()})  # DataParallel prefix stripped
    assert model.config == config and not model.training
    assert_loaded(model, state)


def test_loads_from_a_pth_file(tmp_path):
    state = random_state_dict(TINY, seed=0)
    torch.save(state, tmp_path / "dinov3.pth")
    assert_loaded(load_dinov3(tmp_path / "dinov3.pth", config=TINY), state)


def test_extracts_the_backbone_nested_in_an_mvoformer_checkpoint(tmp_path):
    state = random_state_dict(TINY_PLUS, seed=1)
    model_state = {"module.dinov3.dinov3." + k: v for k, v in state.items()}
    model_state["module.fp_transformer.level_embed"] = torch.zeros(4, 256)
    model_state["module.query_embed.weight"] = torch.zeros(100, 512)
    checkpoint = {"epoch": 49, "model_state": model_state, "optimizer_state": None, "best_result": 1.5,
                  "best_epoch": 40, "test_loss": None, "scaler_state": None}
    nested = extract_dinov3(checkpoint)
    assert list(nested) == list(state) and all(torch.equal(nested[k], state[k]) for k in state)
    assert list(extract_dinov3(model_state)) == list(state)  # the raw state dict works too
    torch.save(checkpoint, tmp_path / "MVOFormer.pth")
    assert_loaded(load_dinov3(tmp_path / "MVOFormer.pth", config=TINY_PLUS), state)


def test_stage_1_checkpoint_has_no_backbone():
    stage1 = {"model_state": {"fp_transformer.level_embed": torch.zeros(4, 256),
                              "backbone.0.body.conv1.weight": torch.zeros(64, 4, 7, 7)}}
    assert extract_dinov3(stage1) is None
    with pytest.raises(CheckpointError, match="MVOFormer checkpoint without DINOv3 weights"):
        load_dinov3(stage1)


@pytest.mark.parametrize("edit,message", [
    (lambda s: s.pop("blocks.1.ls1.gamma"), "missing 1: blocks.1.ls1.gamma"),
    (lambda s: s.update({"head.weight": torch.zeros(3)}), "unexpected 1: head.weight"),
    (lambda s: s.update({"norm.weight": torch.zeros(10)}), r"mis-shaped 1: norm.weight \(10,\) != \(64,\)"),
    (lambda s: s.update({"blocks.0.attn.qkv.bias_mask": torch.ones(192)}), "bias_mask not the K-third mask"),
    (lambda s: s.update({"cls_token": [0.0] * 64}), "cls_token list"),
    (lambda s: [s.pop(k) for k in list(s) if k.startswith("blocks.1.")], "missing 15: blocks.1.norm1.weight, "
                                                                          r".* \(\+11 more\)"),
])
def test_strict_errors_name_the_keys(edit, message):
    state = random_state_dict(TINY, seed=0)
    edit(state)
    with pytest.raises(CheckpointError, match=message) as err:
        load_dinov3(state, config=TINY)
    assert "\n" not in str(err.value) and str(err.value).startswith("state dict: not a DINOv3 tiny state dict")


def test_a_variant_mismatch_is_reported_as_keys():
    with pytest.raises(CheckpointError, match=r"missing \d+: blocks.0.mlp.w1.weight"):
        remap_dinov3(random_state_dict(TINY, seed=0), config=TINY_PLUS)


def test_other_sizes_need_an_explicit_config():
    with pytest.raises(CheckpointError, match="width 64, depth 2, patch 16 and a SwiGLU FFN: not ViT-S/16"):
        detect_variant(random_state_dict(TINY_PLUS, seed=0))


def keys(*names):
    return {name: torch.zeros(1) for name in names}


@pytest.mark.parametrize("state,looks_like", [
    (keys("fnet.conv1.weight", "update_block.encoder.convc1.weight"), "a Sea-RAFT checkpoint"),
    (keys("pos_embed", "patch_embed.proj.weight", "blocks.0.attn.qkv.weight"), "learned pos_embed"),
    (keys("conv1.weight", "layer1.0.conv1.weight"), "a torchvision ResNet"),
    (keys("downsample_layers.0.0.weight", "stages.0.0.gamma"), "ConvNeXt"),
    ({"epoch": 3, "weights": torch.zeros(1)}, r"non-tensor entries \(epoch\)"),
    (keys("a.weight", "b.bias"), r"2 keys, none of a DINOv3 ViT \(first: a.weight, b.bias\)"),
    ({}, "an empty state dict"),
])
def test_non_dinov3_inputs_say_what_they_look_like(state, looks_like):
    with pytest.raises(CheckpointError, match=f"not a DINOv3 ViT: looks like .*{looks_like}"):
        load_dinov3(state)


@pytest.mark.parametrize("config", [TINY, TINY_PLUS], ids=lambda c: c.name)
def test_hf_layout_converts_to_the_same_model(config, tmp_path):
    state = random_state_dict(config, seed=5)
    hf = to_hf(state, config)
    remapped = remap_dinov3(hf, config=config)
    assert list(remapped) == list(state)
    c = config.embed_dim
    for key, value in state.items():
        if key.endswith("attn.qkv.bias"):  # HF drops the (masked) K bias: rebuilt as zeros
            expected = value.clone()
            expected[c:2 * c] = 0
            assert torch.equal(remapped[key], expected)
        else:
            assert torch.equal(remapped[key], value), key
    save_file({k: v.contiguous() for k, v in hf.items()}, tmp_path / "model.safetensors")
    x = torch.randn(1, 3, 32, 64)
    with torch.no_grad():
        ours = load_dinov3(tmp_path / "model.safetensors", config=config).forward_features(x)
        assert torch.equal(ours, load_dinov3(state, config=config).forward_features(x))


def test_unreadable_files_are_named(tmp_path):
    with pytest.raises(CheckpointError, match="absent.pth: no such file"):
        load_dinov3(tmp_path / "absent.pth")
    (tmp_path / "junk.pth").write_bytes(b"not a zip file at all")
    with pytest.raises(CheckpointError, match=r"junk.pth: not a readable checkpoint"):
        load_dinov3(tmp_path / "junk.pth")
    torch.save([torch.zeros(1)], tmp_path / "list.pth")
    with pytest.raises(CheckpointError, match="list.pth: holds a list, not a state dict"):
        load_dinov3(tmp_path / "list.pth")
    (tmp_path / "short.safetensors").write_bytes(b"\x01")
    with pytest.raises(CheckpointError, match=r"short.safetensors: not a readable checkpoint \(not valid safetensors: (?i:.*header)"):
        load_dinov3(tmp_path / "short.safetensors")
