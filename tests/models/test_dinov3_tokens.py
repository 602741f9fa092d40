"""MVOFormer's resize policy and input path (mvoformer.md section 4)."""

from dataclasses import replace

import pytest

from mvoformer.models.dinov3.resize import resize_policy

torch = pytest.importorskip("torch")
F = torch.nn.functional

from mvoformer.models.dinov3 import VITS16, SemanticTokens, load_dinov3, random_state_dict  # noqa: E402


def official_formula(height: int, width: int) -> tuple[int, int]:
    """The official arithmetic: a torch tensor of the default dtype (float32), truncation, floor to 16."""
    scale = torch.min(518 / torch.tensor([height, width]), dim=0)[0]
    return int((height * scale).int()) // 16 * 16, int((width * scale).int()) // 16 * 16


@pytest.mark.parametrize("size,expected", [
    ((480, 640), (384, 512)),  # the evaluation size: 24 x 32 tokens
    ((376, 1241), (144, 512)),  # raw KITTI
    ((480, 752), (320, 512)),  # raw EuRoC
    ((360, 640), (288, 512)),  # Shibuya
    ((640, 480), (512, 384)),  # portrait
    ((518, 518), (512, 512)),
    ((1080, 1920), (288, 512)),
    ((368, 851), (208, 512)),  # float32 rounding: exact arithmetic would give 224 x 512
    ((440, 2035), (112, 512)),  # float32 rounding the other way: exact gives 96 x 512
])
def test_resize_policy_values(size, expected):
    assert resize_policy(*size) == expected
    assert official_formula(*size) == expected


def test_resize_policy_equals_the_official_float32_formula_on_a_sweep():
    sizes = [(h, w) for h in range(16, 1100, 37) for w in range(16, 2100, 53)] + [(184, 851), (736, 1702)]
    for h, w in sizes:
        expected = official_formula(h, w)
        if min(expected) >= 16:
            assert resize_policy(h, w) == expected, (h, w)
        else:  # the official code would hand F.interpolate a zero size
            with pytest.raises(ValueError, match="below one 16-pixel patch"):
                resize_policy(h, w)


@pytest.mark.parametrize("size", [(0, 640), (8, 2000)])
def test_resize_policy_refuses_degenerate_sizes(size):
    with pytest.raises(ValueError, match="resize_policy"):
        resize_policy(*size)


def test_semantic_tokens_follow_the_mvoformer_path():
    config = replace(VITS16, name="tiny", embed_dim=32, depth=1, num_heads=2)
    backbone = load_dinov3(random_state_dict(config, seed=2), config=config)
    image = torch.rand(2, 3, 120, 160, generator=torch.Generator().manual_seed(0)) * 255
    with torch.no_grad():
        tokens = SemanticTokens(backbone)(image)
        # /255, bilinear to 384 x 512 (align_corners=False, no antialias), (x - mean) / std, then the ViT.
        x = F.interpolate(image / 255.0, size=(384, 512), mode="bilinear", align_corners=False)
        mean, std = torch.tensor([0.485, 0.456, 0.406]), torch.tensor([0.229, 0.224, 0.225])
        x = (x - mean.view(1, 3, 1, 1)) / std.view(1, 3, 1, 1)
        expected = backbone.forward_features(x)
    assert tokens.shape == (2, 32, 24, 32)
    assert torch.equal(tokens, expected)
    assert list(SemanticTokens(backbone).state_dict()) == ["backbone." + k for k in backbone.state_dict()]
