"""Official-layout checkpoints load strictly; every kind of mismatch fails naming the key."""

import hashlib
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from mvoformer.models.mvoformer.checkpoint import CheckpointError, load_mvoformer_state
from mvoformer.models.mvoformer.config import MVOFormerConfig
from mvoformer.models.mvoformer.layout import official_layout, random_official_state, semantic_block_prefixes
from mvoformer.models.mvoformer.network import PoseNetwork
from mvoformer.runtime.contract import Configuration

TINY = MVOFormerConfig.tiny()
TINY_FLOW = MVOFormerConfig.tiny(semantic=False)
# A stand-in for the DINOv3 keys (the DINOv3 loader validates those); the loader only strips the prefix.
FAKE_DINO = {"cls_token": (1, 1, 16), "blocks.0.attn.qkv.weight": (48, 16)}


def load(obj, **kwargs):
    kwargs.setdefault("base_config", TINY)  # GroupNorm groups are not readable from the weights
    return load_mvoformer_state(obj, **kwargs)


def loads_strictly(checkpoint):
    net = PoseNetwork(checkpoint.config)
    net.load_state_dict(checkpoint.network_state, strict=True)
    return net


def test_official_layout_counts():
    full = official_layout(MVOFormerConfig.full())
    assert len(full) == 803  # + 212 DINOv3 ViT-S+ keys = the 1015 of MVOFormer.pth
    assert len(official_layout(MVOFormerConfig.full(), {f"k{i}": (1,) for i in range(212)})) == 1015
    assert full["query_embed.weight"] == (100, 512)
    assert full["backbone.0.body.conv1.weight"] == (64, 4, 7, 7)
    assert full["input_proj.3.0.weight"] == (256, 2048, 3, 3)
    assert full["head.MLP_trans.3.0.0.weight"] == (128, 12800)
    assert full["fp_transformer.decoder.uncertainty_module.2.temporal.temporal_block.0.conv1.weight"] == (384, 768, 1, 1)
    assert full["fp_transformer.decoder.layers.0.self_attn.q_rms_norm.gamma"] == (8, 32)
    assert len(official_layout(MVOFormerConfig.flow_only(), semantic_block=False)) == 803 - 6 * 45 - 3 * 6


@pytest.mark.parametrize("wrap", ["raw", "model_state", "module"])
def test_full_loads_strictly(wrap):
    state = random_official_state(TINY, seed=1, dinov3_layout=FAKE_DINO)
    obj = {"raw": state, "model_state": {"epoch": 3, "model_state": state, "optimizer_state": None},
           "module": {"module." + k: v for k, v in state.items()}}[wrap]
    ck = load(obj)
    assert ck.configuration is Configuration.FULL and ck.config == TINY
    assert sorted(ck.dinov3_state) == sorted(FAKE_DINO)
    assert ck.sha256 is None
    net = loads_strictly(ck)
    # The shared block comes from the official copy, the heads from clones 0..L-1.
    block = "fp_transformer.decoder.uncertainty_module.0."
    assert torch.equal(net.decoder.motion_semantic.mask.weight, state[block + "mask.weight"])
    assert torch.equal(net.decoder.motion_semantic.temporal.downsample[1].running_var,
                       state[block + "temporal.temporal_block.0.downsample.1.running_var"])
    assert torch.equal(net.head.heads[1].translation[3].weight, state["head.MLP_trans.1.2.weight"])
    assert torch.equal(net.head.heads[0].rotation[1].bias, state["head.MLP_rot.0.1.0.bias"])
    assert torch.equal(net.resnet.layer1[0].downsample[1].running_mean,
                       state["backbone.0.body.layer1.0.downsample.1.running_mean"])


@pytest.mark.parametrize("semantic_block", [True, False])
def test_flow_only_loads_with_or_without_the_unused_block(semantic_block):
    state = random_official_state(TINY_FLOW, seed=2, semantic_block=semantic_block)
    ck = load(state, base_config=TINY_FLOW)
    assert ck.configuration is Configuration.FLOW_ONLY and ck.dinov3_state is None
    net = loads_strictly(ck)
    assert not hasattr(net.decoder.layers[0], "cross_attn_feature")


def test_full_size_layouts_load():
    for config in (MVOFormerConfig.full(), MVOFormerConfig.flow_only()):
        # Zeros (equal copies) are enough here: keys, shapes and the widths read from them are the test.
        # Expanded scalars: full-size shapes without allocating 50 M floats.
        state = {k: torch.zeros((), dtype=torch.int64 if k.endswith("tracked") else torch.float32).expand(shape)
                 for k, shape in official_layout(config).items()}
        ck = load_mvoformer_state(state, configuration=Configuration.FULL if config.semantic else None)
        assert ck.config == config
        with torch.device("meta"):
            net = PoseNetwork(config)
        assert {k: tuple(v.shape) for k, v in ck.network_state.items()} == {k: tuple(v.shape) for k, v in net.state_dict().items()}


def test_file_round_trip_and_sha256(tmp_path):
    path = tmp_path / "MVOFormer.pth"
    # numpy scalars beside the weights, as training scripts write them, load under weights_only.
    torch.save({"epoch": np.int64(50), "model_state": random_official_state(TINY, dinov3_layout=FAKE_DINO),
                "best_result": np.float64(0.1)}, path)
    ck = load(path)
    assert ck.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    assert ck.source == str(path)
    loads_strictly(ck)


def one_line_error(obj, pattern, **kwargs):
    with pytest.raises(CheckpointError) as info:
        load(obj, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    assert re.search(pattern, message), message
    return message


def test_missing_key_is_named():
    state = random_official_state(TINY, dinov3_layout=FAKE_DINO)
    del state["fp_transformer.encoder.layers.0.norm1.weight"]
    one_line_error(state, r"missing 1: fp_transformer\.encoder\.layers\.0\.norm1\.weight")


def test_wrong_key_is_named():
    state = random_official_state(TINY, dinov3_layout=FAKE_DINO)
    state["fp_transformer.decoder.layers.1.norm9.bias"] = state.pop("fp_transformer.decoder.layers.1.norm3.bias")
    message = one_line_error(state, r"unexpected 1: fp_transformer\.decoder\.layers\.1\.norm9\.bias")
    assert "missing 1: fp_transformer.decoder.layers.1.norm3.bias" in message


def test_shape_mismatch_is_named():
    state = random_official_state(TINY, dinov3_layout=FAKE_DINO)
    state["fp_transformer.decoder.layers.1.norm2.weight"] = torch.ones(31)
    one_line_error(state, r"mis-shaped 1: fp_transformer\.decoder\.layers\.1\.norm2\.weight \(31,\) != \(32,\)")


@pytest.mark.parametrize("copy", [1, 2, 3])  # tiny: 2 layers, 4 copies
def test_differing_semantic_copy_is_named(copy):
    state = random_official_state(TINY, dinov3_layout=FAKE_DINO)
    prefix = semantic_block_prefixes(TINY)[copy]
    state[prefix + "bn.running_mean"] = state[prefix + "bn.running_mean"] + 1e-3
    one_line_error(state, re.escape(prefix + "bn.running_mean") + r" != .*layers\.0\.uncertainty_module\.bn\.running_mean")


def test_partial_unused_block_in_flow_only_fails():
    state = random_official_state(TINY_FLOW, semantic_block=False)
    state["fp_transformer.decoder.layers.0.cross_attn_feature.to_q.weight"] = torch.zeros(32, 32)
    one_line_error(state, r"missing \d+: .*cross_attn_feature", base_config=TINY_FLOW)


def test_full_without_semantic_block_fails():
    state = random_official_state(TINY, semantic_block=False)
    one_line_error(state, r"missing \d+: .*cross_attn_feature", configuration="full")


def test_flow_only_requested_for_full_file_fails():
    state = random_official_state(TINY, dinov3_layout=FAKE_DINO)
    one_line_error(state, r"flow_only requested.*dinov3", configuration="flow_only")


@pytest.mark.parametrize("state, looks_like", [
    ({"cls_token": torch.zeros(1, 1, 384), "storage_tokens": torch.zeros(1, 4, 384),
      "blocks.0.attn.qkv.weight": torch.zeros(1152, 384)}, "DINOv3 backbone"),
    ({"fnet.conv1.weight": torch.zeros(64, 3, 7, 7), "cnet.conv1.weight": torch.zeros(64, 6, 7, 7),
      "update_block.encoder.convc1.weight": torch.zeros(256, 324, 1, 1)}, "Sea-RAFT"),
    ({"state": {}, "param_groups": []}, "optimizer"),
    ({"conv1.weight": torch.zeros(64, 3, 7, 7), "layer1.0.conv1.weight": torch.zeros(64, 64, 1, 1),
      "fc.weight": torch.zeros(1000, 2048)}, "torchvision ResNet"),
])
def test_foreign_state_dict_says_what_it_looks_like(state, looks_like):
    one_line_error(state, "not an MVOFormer checkpoint: it looks like .*" + looks_like)


def test_native_state_dict_is_recognised():
    one_line_error(PoseNetwork(TINY).state_dict(), "this project's own names")


def test_bad_files(tmp_path):
    one_line_error(tmp_path / "absent.pth", "absent.pth: no such file")
    junk = tmp_path / "junk.pth"
    junk.write_bytes(b"not a checkpoint")
    one_line_error(junk, "junk.pth: not a readable checkpoint")
    unsafe = tmp_path / "unsafe.pth"
    torch.save({"model_state": {"x": torch.zeros(1)}, "extra": Path("x")}, unsafe)  # a class weights_only refuses
    one_line_error(unsafe, "unsafe.pth: not a readable checkpoint .*Unsupported global")
    one_line_error([1, 2], "expected a state dict")
