"""Reading the checkpoints of an export: every accepted format loads, every bad input is one clear line."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from mvoformer.models.checkpoint_format import (ConfigError, config_from_checkpoint, config_to_dict,
                                                dataclass_from_dict, training_checkpoint)
from mvoformer.export.sources import SourceError, load_decoder, load_flow_model, load_sources
from mvoformer.models.dinov3 import VITS16PLUS, DINOv3Config, random_state_dict
from mvoformer.models.mvoformer import MVOFormerConfig, random_official_state
from mvoformer.models.sampling import Sampler
from mvoformer.models.sea_raft import SeaRAFTConfig, random_official_state_dict
from mvoformer.runtime.contract import Configuration, FlowSource

from tests.support.tiny_models import TINY_DINO, TINY_SEA_RAFT, tiny_mvoformer_config, write_tiny_checkpoints  # noqa: E501


@pytest.fixture(scope="module")
def sea_raft_s(tmp_path_factory):
    """A released-layout Sea-RAFT S file (both BatchNorm aliases), random weights."""
    path = tmp_path_factory.mktemp("sea_raft") / "Tartan-C-T-TSKH-kitti432x960-S.pth"
    torch.save(random_official_state_dict(SeaRAFTConfig.for_variant("S"), seed=0), path)
    return path


@pytest.mark.parametrize("config", [MVOFormerConfig.tiny(), TINY_SEA_RAFT, TINY_DINO, VITS16PLUS])
def test_config_dicts_round_trip_through_torch_load(config, tmp_path):
    torch.save({"config": config_to_dict(config)}, tmp_path / "c.pth")
    loaded = torch.load(tmp_path / "c.pth", weights_only=True)["config"]
    assert dataclass_from_dict(type(config), loaded, "test") == config


def test_config_from_checkpoint_reads_only_training_checkpoints():
    config = dataclasses.replace(MVOFormerConfig.tiny(), norm_groups=4)
    assert config_from_checkpoint(training_checkpoint({}, config)) == config
    assert config_from_checkpoint({"model_state": {}}) is None  # official: widths from the tensors
    assert config_from_checkpoint({"config": {}}) is None  # not beside a model_state
    with pytest.raises(ConfigError, match="unknown MVOFormerConfig fields: width"):
        config_from_checkpoint({"model_state": {}, "config": {"width": 3}})
    with pytest.raises(ConfigError, match="invalid MVOFormerConfig"):
        config_from_checkpoint({"model_state": {}, "config": {"hidden_dim": 30, "num_heads": 4}})


@pytest.mark.parametrize("own_names", [False, True], ids=["official-layout", "own-names"])
def test_training_checkpoints_load_in_both_layouts_with_the_same_weights(tmp_path, own_names):
    ck = write_tiny_checkpoints(tmp_path / str(own_names), Configuration.FULL, FlowSource.SEA_RAFT, own_names=own_names)
    models = load_sources(ck.mvoformer, ck.sea_raft)
    reference = load_sources(*_paths(write_tiny_checkpoints(tmp_path / "ref", Configuration.FULL, FlowSource.SEA_RAFT)))
    assert models.configuration is Configuration.FULL and models.config == tiny_mvoformer_config("full")
    assert models.decoder.config.norm_groups == 8  # from the config entry: no tensor holds it
    for ours, ref in ((models.decoder, reference.decoder), (models.dino, reference.dino),
                      (models.sea_raft, reference.sea_raft)):
        a, b = ours.state_dict(), ref.state_dict()
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert models.sea_raft.sampler is Sampler.GATHER and models.sea_raft_variant == "custom"
    assert models.dino_variant == TINY_DINO.name


def _paths(ck):
    return ck.mvoformer, ck.sea_raft


def test_official_checkpoints_detect_their_configuration(tmp_path):
    """Official files carry no config: full if DINOv3 weights are inside, flow-only without the semantic block."""
    config = MVOFormerConfig.tiny(semantic=False)
    path = tmp_path / "stage_1_model.pth"
    torch.save({"epoch": 1, "model_state": random_official_state(config, semantic_block=False)}, path)
    decoder = load_decoder(path)
    assert decoder.configuration is Configuration.FLOW_ONLY and decoder.dinov3_state is None
    # Widths from the tensors, the rest from the official config (GroupNorm 32 groups fits hidden 32).
    assert decoder.network.config.hidden_dim == 32 and decoder.network.config.norm_groups == 32


def test_a_dinov3_file_given_as_mvoformer_is_named(tmp_path):
    path = tmp_path / "dinov3_vits16plus.pth"
    torch.save(random_state_dict(dataclasses.replace(VITS16PLUS, depth=1)), path)
    with pytest.raises(SourceError, match=r"--mvoformer .*dinov3_vits16plus.pth: not an MVOFormer checkpoint: "
                                          r"it looks like a DINOv3 backbone"):
        load_decoder(path)


def test_a_truncated_file_is_not_a_readable_checkpoint(tmp_path, sea_raft_s):
    path = tmp_path / "MVOFormer.pth"
    path.write_bytes(sea_raft_s.read_bytes()[:4096])
    with pytest.raises(SourceError, match=r"--mvoformer .*MVOFormer.pth: not a readable checkpoint \("):
        load_decoder(path)
    with pytest.raises(SourceError, match="--sea-raft .*: not a readable checkpoint"):
        load_flow_model(path)


def test_sea_raft_variant_is_checked_against_the_weights(sea_raft_s):
    model, variant, _ = load_flow_model(sea_raft_s)
    assert variant == "S" and model.config == SeaRAFTConfig.for_variant("S") and model.sampler is Sampler.GATHER
    with pytest.raises(SourceError, match="holds variant S weights, --sea-raft-variant M was asked"):
        load_flow_model(sea_raft_s, "M")
    with pytest.raises(SourceError, match=r"--sea-raft-variant L was asked \(L runs M weights for 12 iterations\)"):
        load_flow_model(sea_raft_s, "l")
    with pytest.raises(SourceError, match="unknown Sea-RAFT variant 'X'"):
        load_flow_model(sea_raft_s, "X")


def test_a_ddp_saved_sea_raft_in_a_training_dict_loads_the_same_weights(sea_raft_s, tmp_path):
    released = torch.load(sea_raft_s, weights_only=True)
    reference = load_flow_model(sea_raft_s)[0].state_dict()
    wrapped = {"epoch": 3, "state_dict": {"module." + k: v for k, v in released.items()}}
    torch.save(wrapped, tmp_path / "ddp.pth")
    model, variant, _ = load_flow_model(tmp_path / "ddp.pth")
    state = model.state_dict()
    assert variant == "S" and state.keys() == reference.keys()
    assert all(torch.equal(state[k], reference[k]) for k in state)


def test_variant_l_runs_m_weights_for_12_iterations(tmp_path):
    path = tmp_path / "Tartan-C-T-TSKH-spring540x960-M.pth"
    torch.save(random_official_state_dict(SeaRAFTConfig.for_variant("M"), seed=0), path)
    assert load_flow_model(path)[1] == "M"
    model, variant, _ = load_flow_model(path, "L")
    assert variant == "L" and model.config.iterations == 12 and model.config.trunk_blocks == (3, 4, 6)


def test_a_custom_sea_raft_refuses_a_variant(tmp_path):
    ck = write_tiny_checkpoints(tmp_path, Configuration.FLOW_ONLY, FlowSource.SEA_RAFT)
    with pytest.raises(SourceError, match=r"its own config \(custom\), --sea-raft-variant S was asked"):
        load_flow_model(ck.sea_raft, "S")


def test_an_mvoformer_file_given_as_sea_raft_is_named(tmp_path):
    ck = write_tiny_checkpoints(tmp_path, Configuration.FLOW_ONLY, FlowSource.DIS)
    with pytest.raises(SourceError, match="--sea-raft .*: not a Sea-RAFT checkpoint: it looks like a training"):
        load_flow_model(ck.mvoformer)


def test_an_official_file_with_the_semantic_block_and_no_dinov3_exports_flow_only(tmp_path):
    """The official builder registers the motion-semantic block in stage 1 too: such a file, without DINOv3
    weights, is the flow-only model unless --dinov3 makes it the full one."""
    official = tmp_path / "stage_1_model.pth"
    torch.save({"model_state": random_official_state(MVOFormerConfig.tiny())}, official)
    models = load_sources(official, flow_source="dis")
    assert models.configuration is Configuration.FLOW_ONLY and models.dino is None
    assert models.notes == [f"--mvoformer {official} holds the motion-semantic block but no DINOv3 weights (as "
                            "the official stage-1 file does): exporting the flow-only configuration; pass --dinov3 "
                            "DINOV3.pth for the full model"]
    decoder = load_decoder(official, dinov3_given=True)
    assert decoder.configuration is Configuration.FULL and decoder.note is None


def test_a_full_training_checkpoint_without_dinov3_needs_the_dinov3_option(tmp_path):
    ck = write_tiny_checkpoints(tmp_path / "t", Configuration.FULL, FlowSource.SEA_RAFT, dino_inside=False)
    with pytest.raises(SourceError, match="a full MVOFormer checkpoint without DINOv3 weights: pass --dinov3"):
        load_sources(ck.mvoformer, ck.sea_raft)
    models = load_sources(ck.mvoformer, ck.sea_raft, ck.dinov3)  # with it: fine, and the file is recorded
    assert models.checkpoints["dinov3"].path == ck.dinov3


def test_the_semantic_block_without_dinov3_loads_as_either_configuration_when_told(tmp_path):
    official = tmp_path / "stage_1_model.pth"  # the block present, as the official builder saves stage 1
    torch.save({"model_state": random_official_state(MVOFormerConfig.tiny(semantic=False))}, official)
    assert load_decoder(official, "flow_only").configuration is Configuration.FLOW_ONLY
    assert load_decoder(official, dinov3_given=True).configuration is Configuration.FULL


def test_dinov3_width_must_match_the_token_width(tmp_path):
    ck = write_tiny_checkpoints(tmp_path, Configuration.FULL, FlowSource.DIS, dino_inside=False)
    wide = tmp_path / "wide.pth"
    torch.save(random_state_dict(dataclasses.replace(TINY_DINO, embed_dim=32)), wide)
    # With the checkpoint's dinov3_config (width 16), the strict loader names the mis-shaped keys.
    with pytest.raises(SourceError, match=r"--dinov3 .*wide.pth: not a DINOv3 vits16plus-tiny state dict: mis-shaped 42"):
        load_sources(ck.mvoformer, dinov3=wide)
    # Without it, a released ViT-S+ loads as itself and its width is compared with the decoder's tokens.
    checkpoint = torch.load(ck.mvoformer, weights_only=True)
    del checkpoint["dinov3_config"]
    torch.save(checkpoint, ck.mvoformer)
    vits16plus = tmp_path / "dinov3_vits16plus.pth"
    torch.save(random_state_dict(VITS16PLUS), vits16plus)
    with pytest.raises(SourceError, match="DINOv3 width 384 does not match the MVOFormer token width 16"):
        load_sources(ck.mvoformer, dinov3=vits16plus)


def test_flow_source_options_are_consistent(tmp_path, sea_raft_s):
    ck = write_tiny_checkpoints(tmp_path, Configuration.FLOW_ONLY, FlowSource.SEA_RAFT)
    with pytest.raises(SourceError, match="--sea-raft SEA-RAFT.pth is needed"):
        load_sources(ck.mvoformer)
    with pytest.raises(SourceError, match="not used with --flow-source dis"):
        load_sources(ck.mvoformer, ck.sea_raft, flow_source="dis")
    with pytest.raises(SourceError, match="--dinov3 is not used by the flow-only model"):
        load_sources(ck.mvoformer, ck.sea_raft, dinov3=ck.mvoformer)
    models = load_sources(ck.mvoformer, flow_source="dis", dis_preset="fast")
    assert models.flow_source is FlowSource.DIS and models.dis.preset == "fast" and models.sea_raft is None
    assert models.notes == ["the checkpoint says it was trained on sea_raft flow; this export uses dis"]


def test_dis_parameters_come_from_the_checkpoint(tmp_path):
    ck = write_tiny_checkpoints(tmp_path, Configuration.FLOW_ONLY, FlowSource.DIS)
    models = load_sources(ck.mvoformer)  # no --sea-raft: the checkpoint says DIS
    assert models.flow_source is FlowSource.DIS and models.dis.preset == "medium" and not models.notes
    with pytest.raises(SourceError, match="--dis-preset fast differs from the DIS preset the checkpoint was trained"):
        load_sources(ck.mvoformer, dis_preset="fast")


def test_config_entry_must_agree_with_the_tensors(tmp_path):
    config = MVOFormerConfig.tiny(semantic=False)
    state = random_official_state(config, semantic_block=False)
    path = tmp_path / "bad.pth"
    torch.save(training_checkpoint(state, dataclasses.replace(config, num_queries=16)), path)
    with pytest.raises(SourceError, match=r"config entry disagrees with the tensors: num_queries 16 \(tensors: 8\)"):
        load_decoder(path)


def test_dinov3_config_entry_is_a_dataclass_dict():
    assert dataclass_from_dict(DINOv3Config, config_to_dict(TINY_DINO), "x").ffn.value == "swiglu"
