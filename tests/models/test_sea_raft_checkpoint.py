"""Loading Sea-RAFT weights: remap of both released layouts, strict errors, variant detection, file formats."""

import pytest
import torch
from safetensors.torch import save_file

from mvoformer.models.sea_raft import (
    CheckpointError,
    SeaRAFT,
    SeaRAFTConfig,
    Variant,
    detect_variant,
    load_sea_raft,
    official_layout,
    random_official_state_dict,
    remap_sea_raft,
)

TINY = SeaRAFTConfig(trunk_blocks=(2, 1, 2), initial_dim=8, block_dims=(12, 16, 20), dim=8, radius=2,
                     corr_levels=2, iterations=3, num_blocks=1)
S, M = SeaRAFTConfig.for_variant("S"), SeaRAFTConfig.for_variant("M")


def zeros_official(config):
    """An official-layout dict of zeros (fast at full size; for key/shape logic only)."""
    return {k: torch.zeros(s, dtype=torch.int64 if k.endswith("num_batches_tracked") else torch.float32)
            for k, s in official_layout(config).items()}


@pytest.fixture(scope="module")
def official_tiny():
    return random_official_state_dict(TINY, seed=0)


def load_into(config, state_dict):
    model = SeaRAFT(config)
    model.load_state_dict(remap_sea_raft(state_dict, config), strict=True)
    return model


def test_pth_layout_with_both_aliases(official_tiny):
    assert any(".bn3." in k for k in official_tiny)
    state = load_into(TINY, official_tiny).state_dict()
    for key, value in state.items():
        assert torch.equal(value, official_tiny[key]), key
    assert torch.equal(state["fnet.layer2.0.downsample.1.running_mean"], official_tiny["fnet.layer2.0.bn3.running_mean"])


@pytest.mark.parametrize("keep", ["bn3", "downsample.1"])
def test_single_alias_layouts(official_tiny, keep):
    drop = ".downsample.1." if keep == "bn3" else ".bn3."
    single = {k: v for k, v in official_tiny.items() if drop not in k}
    assert len(single) < len(official_tiny)
    ref = load_into(TINY, official_tiny).state_dict()
    state = load_into(TINY, single).state_dict()
    assert all(torch.equal(state[k], ref[k]) for k in ref)


def test_module_prefix_is_stripped(official_tiny):
    wrapped = {f"module.{k}": v for k, v in official_tiny.items()}
    assert remap_sea_raft(wrapped, TINY).keys() == remap_sea_raft(official_tiny, TINY).keys()


def test_differing_aliases_are_refused(official_tiny):
    bad = dict(official_tiny)
    bad["cnet.layer2.0.bn3.weight"] = bad["cnet.layer2.0.bn3.weight"] + 1
    with pytest.raises(CheckpointError, match=r"cnet\.layer2\.0\.bn3\.weight and cnet\.layer2\.0\.downsample\.1\.weight differ"):
        remap_sea_raft(bad, TINY)


def test_missing_unexpected_misshaped_keys_are_named(official_tiny):
    bad = dict(official_tiny)
    del bad["update_block.refine.0.gamma"]
    bad["update_block.extra.weight"] = torch.zeros(3)
    bad["flow_head.2.weight"] = torch.zeros(6, 16, 1, 1)
    with pytest.raises(CheckpointError) as e:
        remap_sea_raft(bad, TINY)
    message = str(e.value)
    assert "\n" not in message
    assert "missing 1: update_block.refine.0.gamma" in message
    assert "unexpected 1: update_block.extra.weight" in message
    assert "flow_head.2.weight (6, 16, 1, 1) != (6, 16, 3, 3)" in message


def test_wrong_dtype_and_non_tensor_are_named(official_tiny):
    bad = dict(official_tiny)
    bad["init_conv.bias"] = bad["init_conv.bias"].long()
    with pytest.raises(CheckpointError, match=r"wrong dtype 1: init_conv\.bias torch\.int64"):
        remap_sea_raft(bad, TINY)
    bad["init_conv.bias"] = [0.0]
    with pytest.raises(CheckpointError, match=r"init_conv\.bias holds a list"):
        remap_sea_raft(bad, TINY)


def test_variant_detection():
    assert detect_variant(zeros_official(S)) is Variant.S
    assert detect_variant(zeros_official(M)) is Variant.M
    assert detect_variant({f"module.{k}": v for k, v in zeros_official(M).items()}) is Variant.M
    with pytest.raises(CheckpointError, match=r"trunk depths \(2, 1, 2\)"):
        detect_variant(zeros_official(TINY))
    # remap without a config takes the detected variant's released widths
    assert len(remap_sea_raft(zeros_official(M))) == 452
    with pytest.raises(CheckpointError, match="does not fit the given config"):
        remap_sea_raft(zeros_official(S), SeaRAFTConfig.for_variant("S", dim=64))


def test_not_sea_raft_state_dicts():
    dino = {"cls_token": torch.zeros(1, 1, 384), "blocks.0.attn.qkv.weight": torch.zeros(1152, 384)}
    with pytest.raises(CheckpointError, match="DINOv3"):
        remap_sea_raft(dino)


@pytest.fixture(scope="module")
def s_weights():
    return random_official_state_dict(S, seed=3)


def test_load_pth_and_hf_safetensors_give_the_same_model(tmp_path, s_weights):
    pth = tmp_path / "Tartan-C-T-TSKH-kitti432x960-S.pth"
    torch.save(s_weights, pth)
    st = tmp_path / "model.safetensors"
    save_file({k: v for k, v in s_weights.items() if ".downsample.1." not in k}, st)  # HF keeps bn3
    a, b = load_sea_raft(pth), load_sea_raft(st, "S")
    assert a.config == b.config == S and not a.training
    sa, sb = a.state_dict(), b.state_dict()
    assert all(torch.equal(sa[k], sb[k]) and torch.equal(sa[k], s_weights[k]) for k in sa)


def test_variant_mismatch_message(tmp_path, s_weights):
    pth = tmp_path / "SEA-RAFT.pth"
    torch.save(s_weights, pth)
    with pytest.raises(CheckpointError) as e:
        load_sea_raft(pth, "M", option="--sea-raft-variant")
    assert str(e.value) == "SEA-RAFT.pth: holds variant S weights, --sea-raft-variant M was asked"
    with pytest.raises(CheckpointError, match="variant S weights, variant L was asked .L runs M weights"):
        load_sea_raft(pth, "L")
    with pytest.raises(ValueError, match="'XS'"):
        load_sea_raft(pth, "XS")


def test_m_weights_load_as_l(tmp_path):
    st = tmp_path / "m.safetensors"
    save_file(zeros_official(M), st)
    model = load_sea_raft(st, "L")
    assert model.config == SeaRAFTConfig.for_variant("L") and model.config.iterations == 12


def test_training_checkpoint_dict_is_unwrapped(tmp_path, s_weights):
    pth = tmp_path / "ckpt.pth"
    torch.save({"epoch": 3, "model_state": {f"module.{k}": v for k, v in s_weights.items()}}, pth)
    assert load_sea_raft(pth).config == S


def test_own_config_files_load_by_the_same_path_as_the_exporter(tmp_path, official_tiny):
    from mvoformer.models.checkpoint_format import config_to_dict

    path = tmp_path / "sea_raft_tiny.pth"
    torch.save({"config": config_to_dict(TINY), "state_dict": official_tiny}, path)
    model = load_sea_raft(path)
    assert model.config == TINY
    reference = load_into(TINY, official_tiny).state_dict()
    assert all(torch.equal(v, reference[k]) for k, v in model.state_dict().items())
    with pytest.raises(CheckpointError, match=r"sea_raft_tiny.pth: holds a Sea-RAFT of its own config \(custom\), "
                                              r"variant S was asked"):
        load_sea_raft(path, "S")
    torch.save({"config": {"width": 3}, "state_dict": official_tiny}, path)
    with pytest.raises(CheckpointError, match="sea_raft_tiny.pth: its config entry: unknown SeaRAFTConfig fields: width"):
        load_sea_raft(path)


def test_foreign_files_say_what_they_look_like(tmp_path):
    mvo = tmp_path / "MVOFormer.pth"
    torch.save({"epoch": 1, "model_state": {"fp_transformer.level_embed": torch.zeros(4, 256)}}, mvo)
    with pytest.raises(CheckpointError, match=r"MVOFormer\.pth: not a Sea-RAFT checkpoint: .*training checkpoint.*MVOFormer"):
        load_sea_raft(mvo)
    dino = tmp_path / "dinov3_vits16.pth"
    torch.save({"cls_token": torch.zeros(1, 1, 384), "blocks.0.attn.qkv.weight": torch.zeros(1152, 384)}, dino)
    with pytest.raises(CheckpointError, match="dinov3_vits16.pth: not a Sea-RAFT checkpoint: it looks like a DINOv3"):
        load_sea_raft(dino)
    junk = tmp_path / "junk.pth"
    junk.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="junk.pth: not a readable checkpoint"):
        load_sea_raft(junk)
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{broken}")
    with pytest.raises(CheckpointError, match=r"bad.safetensors: not a readable checkpoint \(not valid safetensors: (?i:.*header)"):
        load_sea_raft(bad)
    with pytest.raises(FileNotFoundError, match="absent.pth"):
        load_sea_raft(tmp_path / "absent.pth")

