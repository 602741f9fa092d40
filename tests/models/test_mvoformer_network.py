"""PoseNetwork: official parameter counts, official numbers, sampler parity, contract of its tuples."""

import pytest
import torch

from mvoformer.models.mvoformer.checkpoint import load_mvoformer_state
from mvoformer.models.mvoformer.config import MVOFormerConfig
from mvoformer.models.mvoformer.layout import random_official_state
from mvoformer.models.mvoformer.network import DeployedPoseNetwork, PoseNetwork
from mvoformer.models.sampling import Sampler

TINY = MVOFormerConfig.tiny()
TINY_FLOW = MVOFormerConfig.tiny(semantic=False)


def count(module) -> int:
    return sum(p.numel() for p in module.parameters())


def meta_network(config):
    with torch.device("meta"):
        return PoseNetwork(config)


def test_parameter_counts_match_the_official_model():
    """spec section 6 / the official README: 81,978,791 parameters with DINOv3 ViT-S+."""
    net = meta_network(MVOFormerConfig.full())
    d = 256
    assert count(net.resnet) == 23_458_048
    assert count(net.input_proj) == 5_639_168
    assert [count(layer) for layer in net.encoder.layers] == [756_864] * 3
    # The official layer also holds norm1 (2 * 256), registered and unused.
    assert [count(layer) + 2 * d for layer in net.decoder.layers] == [1_350_272] * 3
    assert count(net.decoder.motion_semantic) == 3_744_769
    assert [count(head) for head in net.head.heads] == [3_383_942] * 3
    assert net.query_embed.weight.numel() == 51_200
    # Official extras we do not build: 4 delta_ref_point MLPs, a 4th head clone, 3 decoder norm1.
    unused = 4 * (2 * (d * d + d) + 3 * d + 3) + 3_383_942 + 3 * 2 * d
    assert count(net) + unused + 28_697_472 == 81_978_791
    flow_only = meta_network(MVOFormerConfig.flow_only())
    cross_attn_feature = 3 * (d * d + d) + 384 * 512 + 512 - (d * d + d)
    assert count(flow_only) == count(net) - 3_744_769 - 3 * cross_attn_feature


def test_frozen_stem():
    net = PoseNetwork(TINY)
    frozen = {name for name, p in net.named_parameters() if not p.requires_grad}
    assert frozen == {"resnet.conv1.weight"} | {f"resnet.{n}" for n, _ in net.resnet.layer1.named_parameters(prefix="layer1")}


def intrinsics_layer(h, w, fx, fy, cx, cy):
    u = torch.arange(w, dtype=torch.float32).view(1, w).expand(h, w)
    v = torch.arange(h, dtype=torch.float32).view(h, 1).expand(h, w)
    return torch.stack([(u - cx + 0.5) / fx, (v - cy + 0.5) / fy])


def tiny_inputs(b=2, h=128, w=160, token_hw=(4, 5), seed=0):
    g = torch.Generator().manual_seed(seed)
    flow = torch.randn(b, 2, h, w, generator=g) * 4
    intrinsics = intrinsics_layer(h, w, 100.0, 100.0, w / 2, h / 2).expand(b, 2, h, w)
    tokens_prev = torch.randn(b, TINY.token_dim, *token_hw, generator=g)
    tokens = torch.randn(b, TINY.token_dim, *token_hw, generator=g)
    return flow, intrinsics, tokens_prev, tokens


def loaded(config, sampler=Sampler.GRID, seed=0):
    ck = load_mvoformer_state(random_official_state(config, seed), configuration="full" if config.semantic else None,
                              base_config=config)
    net = PoseNetwork(ck.config, sampler)
    net.load_state_dict(ck.network_state, strict=True)
    return net.eval()


@pytest.mark.parametrize("config", [TINY, TINY_FLOW], ids=["full", "flow_only"])
def test_samplers_agree_and_shapes(config):
    flow, intrinsics, tokens_prev, tokens = tiny_inputs()
    args = (flow, intrinsics, tokens_prev, tokens) if config.semantic else (flow, intrinsics)
    with torch.no_grad():
        grid = loaded(config, Sampler.GRID)(*args)
        gather = loaded(config, Sampler.GATHER)(*args)
    assert len(grid) == (3 if config.semantic else 2)
    assert grid[0].shape == grid[1].shape == (config.decoder_layers, 2, 3)
    if config.semantic:
        assert grid[2].shape == (config.decoder_layers, 2, 1, 4, 5)
        assert grid[2].min() >= config.uncertainty_min
    assert grid[0].abs().max() > 0.1
    for a, b in zip(grid, gather):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=0)


def test_tokens_prev_defaults_to_tokens_and_order_matters():
    net = loaded(TINY)
    flow, intrinsics, tokens_prev, tokens = tiny_inputs()
    with torch.no_grad():
        same = net(flow, intrinsics, None, tokens)
        explicit = net(flow, intrinsics, tokens, tokens)
        swapped = net(flow, intrinsics, tokens, tokens_prev)
        ordered = net(flow, intrinsics, tokens_prev, tokens)
    for a, b in zip(same, explicit):
        torch.testing.assert_close(a, b, atol=0, rtol=0)
    assert (swapped[0] - ordered[0]).abs().max() > 1e-3


def test_motion_and_deployed_pose_network():
    net = loaded(TINY)
    flow, intrinsics, tokens_prev, tokens = tiny_inputs()
    with torch.no_grad():
        t, r, u = net(flow, intrinsics, tokens_prev, tokens)
        motion, uncertainty = DeployedPoseNetwork(net)(flow, intrinsics, tokens_prev, tokens)
    std = torch.tensor(TINY.pose_std)
    torch.testing.assert_close(motion, torch.cat([t[-1], r[-1]], 1) * std, atol=0, rtol=0)
    torch.testing.assert_close(uncertainty, u[-1], atol=0, rtol=0)
    flow_net = loaded(TINY_FLOW)
    with torch.no_grad():
        out = DeployedPoseNetwork(flow_net)(flow, intrinsics)
    assert len(out) == 1 and out[0].shape == (2, 6)


def test_bad_inputs_are_named():
    net = PoseNetwork(TINY).eval()
    flow, intrinsics, tokens_prev, tokens = tiny_inputs()
    with pytest.raises(ValueError, match="needs DINO tokens"):
        net(flow, intrinsics)
    with pytest.raises(ValueError, match="tokens must be"):
        net(flow, intrinsics, None, tokens[:, :8])
    with pytest.raises(ValueError, match="flow and intrinsics"):
        net(flow[:, :1], intrinsics, tokens_prev, tokens)
    with pytest.raises(ValueError, match="takes no DINO tokens"):
        PoseNetwork(TINY_FLOW)(flow, intrinsics, tokens_prev, tokens)


def test_gradients_flow_in_train_mode():
    # Random weights everywhere: the official init zeroes the heads' last layers and the MSDA query
    # projections, which would leave some gradients exactly zero at step 0.
    net = loaded(TINY).train()
    calls_before = int(net.decoder.motion_semantic.bn.num_batches_tracked)
    flow, intrinsics, tokens_prev, tokens = tiny_inputs()
    t, r, u = net(flow, intrinsics, tokens_prev, tokens)
    (t.square().sum() + r.square().sum() + u.sum()).backward()
    missing = [n for n, p in net.named_parameters() if p.requires_grad and (p.grad is None or not p.grad.abs().sum() > 0)]
    assert missing == []
    assert net.resnet.conv1.weight.grad is None
    # The shared block's batch norms saw three calls (one per decoder layer).
    assert int(net.decoder.motion_semantic.bn.num_batches_tracked) - calls_before == TINY.decoder_layers


# Official VOTransformer outputs (Sun-Shun/MVOFormer at 480x640 on CPU with the reference deformable
# core) for random_official_state(seed=7) and the inputs below; ours agreed to 2e-6.
OFFICIAL = {
    "full": dict(
        T=[[0.274784, 0.353122, -0.902829], [0.508081, 0.908429, -0.876352], [0.011904, 2.176845, -1.068258]],
        R=[[-0.149437, -0.349153, -0.048028], [0.262637, -0.651749, 0.541647], [-0.015366, -0.715497, 1.0515]],
        U_mean=[0.493985, 0.784975, 0.676487],
        U_row0=[0.929249, 0.238543, 1.069523, 0.867303, 0.565114, 1.012184],
        U_row23_tail=[0.365319, 0.35198, 1.047701, 0.682088]),
    "flow_only": dict(
        T=[[-0.198961, 0.476447, -1.075324], [0.04233, 0.589445, -0.929168], [-0.551036, 1.673447, -0.853527]],
        R=[[-0.25662, -0.733856, -0.281621], [0.614867, -0.872816, 0.087253], [0.379985, 0.004554, -0.008732]]),
}


# One full-size forward in the fast suite; the flow-only one (a subset of the same code) is slow.
@pytest.mark.parametrize("name", ["full", pytest.param("flow_only", marks=pytest.mark.slow)])
def test_official_numbers_at_480x640(name):
    config = MVOFormerConfig.full() if name == "full" else MVOFormerConfig.flow_only()
    net = loaded(config, seed=7)
    g = torch.Generator().manual_seed(2024)
    flow = torch.randn(1, 2, 480, 640, generator=g) * 8
    intrinsics = intrinsics_layer(480, 640, 320.0, 320.0, 320.0, 240.0)[None]
    tokens_prev = torch.randn(1, 384, 24, 32, generator=g)
    tokens = torch.randn(1, 384, 24, 32, generator=g)
    with torch.no_grad():
        out = net(flow, intrinsics, tokens_prev, tokens) if config.semantic else net(flow, intrinsics)
    expected = OFFICIAL[name]
    tol = dict(atol=5e-5, rtol=0)
    torch.testing.assert_close(out[0][:, 0], torch.tensor(expected["T"]), **tol)
    torch.testing.assert_close(out[1][:, 0], torch.tensor(expected["R"]), **tol)
    if config.semantic:
        u = out[2][:, 0, 0]  # (L, 24, 32)
        torch.testing.assert_close(u.mean(dim=(1, 2)), torch.tensor(expected["U_mean"]), **tol)
        torch.testing.assert_close(u[-1, 0, :6], torch.tensor(expected["U_row0"]), **tol)
        torch.testing.assert_close(u[-1, 23, -4:], torch.tensor(expected["U_row23_tail"]), **tol)
