"""Sea-RAFT configuration presets and the released checkpoint layout (key counts, parameter counts)."""

import pytest
import torch

from mvoformer.models.sea_raft import (
    SeaRAFT,
    SeaRAFTConfig,
    Variant,
    model_layout,
    official_layout,
    parameter_count,
    parse_variant,
)

# Facts of the release (SEA-RAFT .pth files and the official model's parameters()).
RELEASED = {Variant.S: (276, 8_883_460), Variant.M: (472, 19_663_876)}
TINY = SeaRAFTConfig(trunk_blocks=(2, 1, 2), initial_dim=8, block_dims=(12, 16, 20), dim=8, radius=2,
                     corr_levels=2, iterations=3, num_blocks=1)


def test_presets():
    s, m, big = (SeaRAFTConfig.for_variant(v) for v in "SML")
    assert (s.trunk_blocks, s.iterations) == ((2, 2, 2), 4)
    assert (m.trunk_blocks, m.iterations) == ((3, 4, 6), 4)
    assert (big.trunk_blocks, big.iterations) == ((3, 4, 6), 12)
    assert s == SeaRAFTConfig()
    assert (s.initial_dim, s.block_dims, s.dim, s.radius, s.corr_levels, s.num_blocks) == (64, (64, 128, 256), 128, 4, 4, 2)
    assert (s.use_var, s.var_min, s.var_max) == (True, 0.0, 10.0)
    assert (s.feature_dim, s.window, s.corr_channels) == (256, 9, 324)
    assert SeaRAFTConfig.for_variant("m", iterations=7).iterations == 7
    assert parse_variant("l") is Variant.L


@pytest.mark.parametrize("bad", [{"dim": 7}, {"trunk_blocks": (2, 2)}, {"radius": 0}, {"iterations": -1}])
def test_bad_config_is_refused(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        SeaRAFTConfig(**bad)


def test_unknown_variant_is_named():
    with pytest.raises(ValueError, match="'XL'"):
        SeaRAFTConfig.for_variant("XL")


@pytest.mark.parametrize("variant", [Variant.S, Variant.M])
def test_released_key_and_parameter_counts(variant):
    config = SeaRAFTConfig.for_variant(variant)
    keys, params = RELEASED[variant]
    official = official_layout(config)
    assert len(official) == keys
    aliases = [k for k in official if ".bn3." in k]
    assert len(aliases) == 2 * 2 * 5  # layer2.0 and layer3.0 of both encoders, 5 BN entries each
    assert len(model_layout(config)) == keys - len(aliases)
    assert parameter_count(config) == params
    model = SeaRAFT(config)
    assert sum(p.numel() for p in model.parameters()) == params


@pytest.mark.parametrize("config", [SeaRAFTConfig.for_variant("S"), SeaRAFTConfig.for_variant("M"), TINY],
                         ids=["S", "M", "tiny"])
def test_model_state_dict_is_the_layout(config):
    """Names, order and shapes of the module tree equal the layout spelled out from the architecture."""
    state = SeaRAFT(config).state_dict()
    assert [(k, tuple(v.shape)) for k, v in state.items()] == list(model_layout(config).items())
    official = official_layout(config)
    assert all(k in official for k in state)


def test_official_layout_spot_checks():
    s = official_layout(SeaRAFTConfig.for_variant("S"))
    assert s["cnet.conv1.weight"] == (64, 6, 7, 7)
    assert s["fnet.conv1.weight"] == (64, 3, 7, 7)
    assert s["fnet.layer2.0.bn3.running_var"] == s["fnet.layer2.0.downsample.1.running_var"] == (128,)
    assert s["fnet.layer3.0.downsample.0.weight"] == (256, 128, 1, 1)
    assert s["cnet.final_conv.weight"] == (256, 256, 1, 1)
    assert s["upsample_weight.2.weight"] == (576, 256, 1, 1)
    assert s["flow_head.2.weight"] == (6, 256, 3, 3)
    assert s["update_block.encoder.convc1.weight"] == (256, 324, 1, 1)
    assert s["update_block.encoder.conv.weight"] == (126, 256, 3, 3)
    assert s["update_block.refine.1.pwconv1.weight"] == (512, 384)
    assert s["update_block.refine.1.final.weight"] == (128, 384, 1, 1)
    assert s["cnet.bn1.num_batches_tracked"] == ()
    assert "fnet.layer1.0.downsample.0.weight" not in s  # 64 -> 64 at stride 1: no shortcut conv
    assert torch.Size(s["update_block.refine.0.gamma"]) == torch.Size([384])
