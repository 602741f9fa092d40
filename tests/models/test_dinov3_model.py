"""The ViT against an independent float64 re-derivation and against numbers of the official code.

The fingerprints below were computed by facebookresearch/dinov3 (commit 6876159a, ``DinoVisionTransformer``
built with the hub arguments of dinov3_vits16 / dinov3_vits16plus, widths shrunk for the tiny ones), loaded
with ``random_state_dict(config, seed)``, on the inputs built here. Our model reproduced them bit for bit
on the machine that recorded them; the tolerance leaves room for other CPUs' float rounding.
"""

import math
from dataclasses import replace

import pytest

torch = pytest.importorskip("torch")
F = torch.nn.functional

from mvoformer.models.dinov3 import (VITS16, VITS16PLUS, DINOv3Config, DINOv3ViT, FFNKind,  # noqa: E402
                                     SemanticTokens, load_dinov3, random_state_dict)

TINY_MLP = replace(VITS16, name="tiny_mlp", embed_dim=64, depth=2, num_heads=2)
TINY_SWIGLU = replace(VITS16PLUS, name="tiny_swiglu", embed_dim=64, depth=2, num_heads=2)
FINGERPRINT_INDEX = [0, 7, 100, 1001, 2500, 4321, 6000, 9000]

OFFICIAL = {
    "tiny_mlp": {
        "features": ([-0.104324, -0.5653487, -0.6308159, -0.4170267, -1.5061492, 0.3285405, -0.3951702, -0.8835832],
                     -4.86083, 1220.42378),
        "cls": ([-0.389578, -0.6983262, 0.4985657, 0.5921853, 0.1767318, 0.1132572, 0.5601738, -0.8598198],
                0.76496, 50.97347),
        "train_seed5": ([-0.120726, -0.4937114, -0.7662422, -0.4446891, -1.7346634, 0.3275841, -0.6079232, -0.8110521],
                        -5.30165, 1215.82166),
    },
    "tiny_swiglu": {
        "features": ([0.018492, -0.591663, -1.6574903, 0.7367215, -0.9755937, 0.8566284, 0.6977479, 0.7097862],
                     -6.84384, 1246.11099),
        "cls": ([-0.4577033, -0.5103344, 0.6115444, 1.6518813, -0.1640109, 0.2535525, 0.1262419, -0.7692441],
                0.46537, 51.96707),
        "train_seed5": ([0.1115502, -0.6499161, -1.6796441, 0.6203793, -0.8444959, 0.9251571, 0.2455284, 0.5981188],
                        -7.21939, 1242.27816),
    },
}
# dinov3_vits16plus, random_state_dict(seed=1), MVOFormer's tensor_reshape_gpu + get_intermediate_layers(n=4)[-1].
OFFICIAL_VITS16PLUS_480X640 = ([0.6428493, 1.2705681, -0.7448855, -0.5941051, 0.6734766, -0.3045006, -2.2931194,
                                -0.7705653], -305.13384, 235450.28326)


def assert_fingerprint(tensor, expected, atol=1e-4):
    values, total, abs_total = expected
    flat = tensor.detach().double().flatten()
    picked = torch.tensor([float(flat[i % flat.numel()]) for i in FINGERPRINT_INDEX], dtype=torch.float64)
    assert torch.allclose(picked, torch.tensor(values, dtype=torch.float64), atol=atol, rtol=0), picked.tolist()
    assert math.isclose(float(flat.sum()), total, abs_tol=max(1e-3, 1e-5 * abs_total))
    assert math.isclose(float(flat.abs().sum()), abs_total, rel_tol=1e-5)


def tiny_input():
    return torch.randn(1, 3, 64, 96, generator=torch.Generator().manual_seed(11))


@pytest.mark.parametrize("config", [TINY_MLP, TINY_SWIGLU], ids=lambda c: c.name)
def test_matches_official_fingerprints(config):
    model = load_dinov3(random_state_dict(config, seed=7), config=config)
    expected = OFFICIAL[config.name]
    x = tiny_input()
    with torch.no_grad():
        features = model.forward_features(x)
        assert features.shape == (1, 64, 4, 6)
        assert_fingerprint(features, expected["features"])
        assert_fingerprint(model.forward_cls(x), expected["cls"])
        model.train()
        torch.manual_seed(5)  # the official draws its RoPE rescale from the global RNG, once per block
        assert_fingerprint(model.forward_features(x), expected["train_seed5"])


def test_vits16plus_semantic_tokens_at_480x640_match_official():
    model = load_dinov3(random_state_dict(VITS16PLUS, seed=1))
    image = torch.rand(1, 3, 480, 640, generator=torch.Generator().manual_seed(3)) * 255
    with torch.no_grad():
        tokens = SemanticTokens(model)(image)
    assert tokens.shape == (1, 384, 24, 32)
    assert_fingerprint(tokens, OFFICIAL_VITS16PLUS_480X640)


def reference_tokens(state: dict, config: DINOv3Config, image: torch.Tensor) -> torch.Tensor:
    """All tokens after the final norm, written out from the spec in float64 with complex-number RoPE."""
    s = {k: v.double() for k, v in state.items()}
    c, heads, hd, eps = config.embed_dim, config.num_heads, config.head_dim, config.norm_eps
    grid = F.conv2d(image.double(), s["patch_embed.proj.weight"], s["patch_embed.proj.bias"], stride=16)
    h, w = grid.shape[-2:]
    x = torch.cat((s["cls_token"], s["storage_tokens"], grid.flatten(2).transpose(1, 2)), dim=1)
    rows = ((torch.arange(h, dtype=torch.float64) + 0.5) / h) * 2 - 1
    cols = ((torch.arange(w, dtype=torch.float64) + 0.5) / w) * 2 - 1
    periods = torch.tensor([100.0 ** (2 * i / (hd // 2)) for i in range(hd // 4)], dtype=torch.float64)
    theta = torch.cat((2 * math.pi * rows.repeat_interleave(w)[:, None] / periods,
                       2 * math.pi * cols.repeat(h)[:, None] / periods), dim=1)  # (hw, hd/2)
    turn = torch.exp(1j * theta)
    prefix = 1 + config.n_storage_tokens

    def rotate(t):  # (heads, n, hd): pairs (j, j + hd/2) of the patch tokens as complex numbers
        z = torch.complex(t[:, prefix:, : hd // 2], t[:, prefix:, hd // 2:]) * turn
        return torch.cat((t[:, :prefix], torch.cat((z.real, z.imag), dim=-1)), dim=1)

    for i in range(config.depth):
        b = f"blocks.{i}."
        y = F.layer_norm(x[0], (c,), s[b + "norm1.weight"], s[b + "norm1.bias"], eps)
        bias = s[b + "attn.qkv.bias"].clone()
        bias[c:2 * c] = 0  # no K bias
        q, k, v = (y @ s[b + "attn.qkv.weight"].T + bias).split(c, dim=-1)
        q, k, v = (t.reshape(-1, heads, hd).transpose(0, 1) for t in (q, k, v))
        q, k = rotate(q), rotate(k)
        attn = torch.softmax(q @ k.transpose(1, 2) / math.sqrt(hd), dim=-1) @ v
        attn = attn.transpose(0, 1).reshape(-1, c) @ s[b + "attn.proj.weight"].T + s[b + "attn.proj.bias"]
        x = x + s[b + "ls1.gamma"] * attn
        y = F.layer_norm(x[0], (c,), s[b + "norm2.weight"], s[b + "norm2.bias"], eps)
        if config.ffn is FFNKind.MLP:
            hidden = F.gelu(y @ s[b + "mlp.fc1.weight"].T + s[b + "mlp.fc1.bias"])
            out = hidden @ s[b + "mlp.fc2.weight"].T + s[b + "mlp.fc2.bias"]
        else:
            gate = F.silu(y @ s[b + "mlp.w1.weight"].T + s[b + "mlp.w1.bias"])
            hidden = gate * (y @ s[b + "mlp.w2.weight"].T + s[b + "mlp.w2.bias"])
            out = hidden @ s[b + "mlp.w3.weight"].T + s[b + "mlp.w3.bias"]
        x = x + s[b + "ls2.gamma"] * out
    return F.layer_norm(x, (c,), s["norm.weight"], s["norm.bias"], eps)


@pytest.mark.parametrize("config", [TINY_MLP, TINY_SWIGLU], ids=lambda c: c.name)
def test_matches_an_independent_float64_derivation(config):
    state = random_state_dict(config, seed=3)
    model = load_dinov3(state, config=config)
    image = torch.randn(1, 3, 48, 80, generator=torch.Generator().manual_seed(0))
    expected = reference_tokens(state, config, image)  # (1, 5 + 15, C)
    with torch.no_grad():
        features = model.forward_features(image)  # (1, C, 3, 5)
        cls = model.forward_cls(image)
    assert features.shape == (1, 64, 3, 5)
    patches = expected[:, 5:].reshape(1, 3, 5, 64).permute(0, 3, 1, 2)
    assert torch.allclose(features.double(), patches, atol=1e-4)
    assert torch.allclose(cls.double(), expected[:, 0], atol=1e-4)


def test_masked_k_bias_has_no_effect():
    config = TINY_MLP
    state = random_state_dict(config, seed=4)
    model = load_dinov3(state, config=config)
    x = torch.randn(1, 3, 32, 48, generator=torch.Generator().manual_seed(1))
    qkv = model.blocks[0].attn.qkv
    tokens = torch.randn(1, 7, 64)
    with torch.no_grad():
        k = qkv(tokens)[..., 64:128]
        assert torch.equal(k, F.linear(tokens, qkv.weight[64:128]))  # K carries no bias at all
        before = model.forward_features(x)
        qkv.bias[64:128] += 10.0  # the K third: masked
        assert torch.equal(model.forward_features(x), before)
        qkv.bias[:64] += 0.5  # the Q third: used
        assert not torch.allclose(model.forward_features(x), before, atol=1e-3)


def test_eval_mode_forward_draws_no_random_numbers():
    model = load_dinov3(random_state_dict(TINY_MLP, seed=0), config=TINY_MLP)
    state = torch.get_rng_state()
    with torch.no_grad():
        model.forward_features(tiny_input())
    assert torch.equal(torch.get_rng_state(), state)


def test_token_order_is_cls_storage_patches():
    model = DINOv3ViT(TINY_MLP).eval()
    tokens, (h, w) = model.embed(torch.zeros(2, 3, 32, 48))
    assert (h, w) == (2, 3) and tokens.shape == (2, 1 + 4 + 6, 64)
    assert torch.equal(tokens[0, 0], model.cls_token[0, 0])
    assert torch.equal(tokens[1, 1:5], model.storage_tokens[0])
    bias = model.patch_embed.proj.bias  # a zero image gives the conv bias in every patch
    assert torch.equal(tokens[0, 5:], bias.expand(6, -1))
