"""The official AdamW, parameter groups and per-epoch schedule."""

from __future__ import annotations

import math

import pytest
import torch

from mvoformer.models.mvoformer import MVOFormerConfig, PoseNetwork, official_layout
from mvoformer.models.mvoformer.checkpoint import official_to_network_key
from mvoformer.models.training.config import OptimizerConfig, ScheduleConfig
from mvoformer.models.training.optim import EpochSchedule, OfficialAdamW, build_optimizer, epoch_lr


def test_schedule_values_of_the_official_recipe():
    """Warm-up 1e-5 -> 5e-5 over 3 epochs (cosine), then CosineAnnealingLR(T_max = 47, eta_min = 1e-7)."""
    lr = [epoch_lr(e, 50, 5e-5, ScheduleConfig()) for e in range(50)]
    assert lr[:4] == pytest.approx([1e-5, 2e-5, 4e-5, 5e-5], rel=1e-12)
    assert lr[4] == pytest.approx(1e-7 + (5e-5 - 1e-7) * (1 + math.cos(math.pi / 47)) / 2, rel=1e-12)
    assert lr[49] == pytest.approx(1e-7 + (5e-5 - 1e-7) * (1 + math.cos(math.pi * 46 / 47)) / 2, rel=1e-12)
    assert all(a >= b for a, b in zip(lr[3:], lr[4:]))
    assert epoch_lr(0, 5, 1e-3, ScheduleConfig(warmup_epochs=0)) == 1e-3


def test_epoch_schedule_state_round_trip():
    p = torch.nn.Parameter(torch.zeros(2))
    opt = torch.optim.SGD([p], lr=1.0)
    s = EpochSchedule(opt, 10, 5e-5, ScheduleConfig())
    s.set_epoch(6)
    opt.param_groups[0]["lr"] = 0.0
    t = EpochSchedule(opt, 10, 5e-5, ScheduleConfig())
    t.load_state_dict(s.state_dict())
    assert opt.param_groups[0]["lr"] == epoch_lr(6, 10, 5e-5, ScheduleConfig())


def test_official_adamw_update_by_hand():
    """p <- p - lr sqrt(1 - b2^t) / (1 - b1^t) (wd p + m / (sqrt(v) + eps)) on one scalar."""
    p = torch.nn.Parameter(torch.tensor([2.0], dtype=torch.float64))
    opt = OfficialAdamW([p], lr=0.1, betas=(0.9, 0.99), eps=1e-3, weight_decay=0.5)
    value, m, v = 2.0, 0.0, 0.0
    for t, g in enumerate([0.3, -1.2, 0.7], start=1):
        p.grad = torch.tensor([g], dtype=torch.float64)
        opt.step()
        m, v = 0.9 * m + 0.1 * g, 0.99 * v + 0.01 * g * g
        value -= 0.1 * math.sqrt(1 - 0.99**t) / (1 - 0.9**t) * (0.5 * value + m / (math.sqrt(v) + 1e-3))
        assert p.item() == pytest.approx(value, rel=1e-14)


def test_no_decay_exactly_on_biases():
    net = PoseNetwork(MVOFormerConfig.tiny(semantic=True))
    opt = build_optimizer(net, OptimizerConfig(weight_decay=1e-4))
    no_decay, decay = opt.param_groups
    names = {id(p): n for n, p in net.named_parameters()}
    assert no_decay["weight_decay"] == 0.0 and decay["weight_decay"] == 1e-4
    assert all(names[id(p)].endswith("bias") for p in no_decay["params"])
    assert all("bias" not in names[id(p)] for p in decay["params"])
    trainable = [p for p in net.parameters() if p.requires_grad]
    assert len(no_decay["params"]) + len(decay["params"]) == len(trainable)
    assert not any(p is q for q in trainable for p in net.resnet.layer1.parameters())  # frozen stem left out


def test_bias_rule_picks_the_same_tensors_as_on_official_names():
    """The official rule tests official names; ours tests ours: the same tensors must come out."""
    config = MVOFormerConfig.tiny(semantic=True)
    params = {n for n, _ in PoseNetwork(config).named_parameters()}
    mapped = {official_to_network_key(key, config): key for key in official_layout(config)}
    checked = [n for n in params if n in mapped]
    assert len(checked) == len(params)
    assert all(("bias" in mapped[n]) == ("bias" in n) for n in checked)
