"""RoPE tables against the spec's formulas, computed independently here (mvoformer.md section 9)."""

import math
from dataclasses import replace

import pytest

torch = pytest.importorskip("torch")

from mvoformer.models.dinov3 import VITS16, CoordNorm, RopeEmbedding, apply_rope, rope_periods  # noqa: E402


def spec_angles(h: int, w: int, head_dim: int = 64, base: float = 100.0) -> torch.Tensor:
    """(h*w, head_dim) angles by the spec, in float64: periods 100^(2i/32), coords (arange(0.5, n)/n)*2-1,
    2 pi coord / period, row angles then column angles, the whole repeated twice."""
    quarter = head_dim // 4
    periods = torch.tensor([base ** (2 * i / (head_dim // 2)) for i in range(quarter)], dtype=torch.float64)
    rows = (torch.arange(0.5, h, dtype=torch.float64) / h) * 2 - 1
    cols = (torch.arange(0.5, w, dtype=torch.float64) / w) * 2 - 1
    table = torch.zeros(h * w, head_dim // 2, dtype=torch.float64)
    for r in range(h):
        for c in range(w):
            table[r * w + c, :quarter] = 2 * math.pi * rows[r] / periods
            table[r * w + c, quarter:] = 2 * math.pi * cols[c] / periods
    return torch.cat((table, table), dim=1)


def test_periods_are_base_to_the_2i_over_32():
    expected = torch.tensor([100.0 ** (2 * i / 32) for i in range(16)], dtype=torch.float64)
    assert torch.allclose(rope_periods(64, 100.0).double(), expected, rtol=1e-6, atol=0)
    assert RopeEmbedding(VITS16).periods.shape == (16,)


@pytest.mark.parametrize("h,w", [(24, 32), (3, 5), (1, 1)])
def test_tables_match_the_spec_formula(h, w):
    sin, cos = RopeEmbedding(VITS16).eval()(h, w)
    angles = spec_angles(h, w)
    assert sin.shape == cos.shape == (h * w, 64) and sin.dtype == torch.float32
    assert torch.allclose(sin.double(), angles.sin(), atol=2e-6)
    assert torch.allclose(cos.double(), angles.cos(), atol=2e-6)


def test_min_and_max_normalisation_divide_by_the_shorter_or_longer_side():
    h, w = 2, 4
    for mode, div in ((CoordNorm.MIN, 2), (CoordNorm.MAX, 4)):
        sin, _ = RopeEmbedding(replace(VITS16, rope_normalize=mode)).eval()(h, w)
        # The column angle of the first period (index 16) at column c is 2 pi ((c + 0.5)/div * 2 - 1).
        cols = torch.tensor([2 * math.pi * ((c + 0.5) / div * 2 - 1) for c in range(w)])
        assert torch.allclose(sin[:w, 16], cols.sin(), atol=1e-6)


def test_rotation_turns_pairs_j_and_j_plus_half_by_their_angle():
    """x (n, D) seen as complex numbers z_j = x_j + i x_{j+D/2}: RoPE multiplies z_j by exp(i theta_j)."""
    h, w = 2, 3
    sin, cos = RopeEmbedding(VITS16).eval()(h, w)
    x = torch.randn(1, 1, h * w, 64, dtype=torch.float64)
    z = torch.complex(x[..., :32], x[..., 32:]) * torch.exp(1j * spec_angles(h, w)[:, :32])
    rotated = apply_rope(x, sin.double(), cos.double())
    assert torch.allclose(rotated, torch.cat((z.real, z.imag), dim=-1), atol=1e-5)


def test_eval_mode_is_deterministic_and_draws_nothing():
    rope = RopeEmbedding(VITS16).eval()
    state = torch.get_rng_state()
    first, second = rope(4, 6), rope(4, 6)
    assert torch.equal(torch.get_rng_state(), state)
    assert torch.equal(first[0], second[0]) and torch.equal(first[1], second[1])


def test_training_rescales_coordinates_by_one_log_uniform_draw():
    """Official: coords *= exp(U[-ln 2, ln 2]) from torch.empty(1).uniform_, once per evaluation."""
    rope = RopeEmbedding(VITS16).train()
    torch.manual_seed(42)
    sin, _ = rope(3, 4)
    torch.manual_seed(42)
    factor = torch.empty(1).uniform_(-math.log(2.0), math.log(2.0)).exp().double()
    assert 0.5 <= float(factor) <= 2.0 and abs(float(factor) - 1) > 1e-3
    assert torch.allclose(sin.double(), (spec_angles(3, 4) * factor).sin(), atol=1e-5)
    assert not torch.allclose(rope(3, 4)[0], sin)  # a fresh draw each call


def test_shift_and_jitter_follow_the_official_draw_order():
    """shift (2 draws), then jitter (2), then rescale (1), each from the global RNG."""
    config = replace(VITS16, rope_shift=0.1, rope_jitter=1.5, rope_rescale=2.0)
    rope = RopeEmbedding(config).train()
    torch.manual_seed(7)
    sin, _ = rope(2, 3)
    torch.manual_seed(7)
    shift = torch.empty(2).uniform_(-0.1, 0.1).double()
    jitter = torch.empty(2).uniform_(-math.log(1.5), math.log(1.5)).exp().double()
    rescale = torch.empty(1).uniform_(-math.log(2.0), math.log(2.0)).exp().double()
    rows = (torch.arange(0.5, 2, dtype=torch.float64) / 2) * 2 - 1
    cols = (torch.arange(0.5, 3, dtype=torch.float64) / 3) * 2 - 1
    coords = torch.stack(torch.meshgrid(rows, cols, indexing="ij"), -1).reshape(-1, 2)
    coords = (coords + shift) * jitter * rescale
    periods = rope_periods(64, 100.0).double()
    angles = (2 * math.pi * coords[:, :, None] / periods).flatten(1)
    assert torch.allclose(sin.double(), torch.cat((angles, angles), 1).sin(), atol=1e-5)
