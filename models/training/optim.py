"""The official optimiser and learning-rate schedule (``Tool/Utils/optimizer.py``, ``scheduler.py``, ``Trainer.py``).

Parameter groups: every trainable parameter whose name contains ``bias`` gets no weight decay; all others
(weights, norm scales, embeddings, RMS-norm gammas) get ``weight_decay``: the official rule is the name test.

AdamW, the official variant (not ``torch.optim.AdamW``): with ``m, v`` the usual moments and
``a_t = lr * sqrt(1 - b2^t) / (1 - b1^t)``, ``p <- p - a_t * (wd * p + m / (sqrt(v) + eps))``: the
decay is scaled by the bias-corrected step and eps is added to the uncorrected ``sqrt(v)``.

Schedule, one value per epoch e (0-based), stepped once per epoch as the official trainer does:
e < W: ``init + (lr - init) * (1 - cos(pi e / W)) / 2`` (cosine warm-up); then
``min + (lr - min) * (1 + cos(pi (e - W) / max(E - W, 1))) / 2`` (CosineAnnealingLR, T_max = E - W).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import torch
from torch import nn
from torch.optim import Optimizer

from mvoformer.models.training.config import OptimizerConfig, ScheduleConfig


class OfficialAdamW(Optimizer):
    """AdamW as MVOFormer trains with it (see the module docstring); state per parameter: step, m, v."""

    def __init__(self, params: Iterable, lr: float = 1e-3, betas: tuple[float, float] = (0.9, 0.999),
                 eps: float = 1e-8, weight_decay: float = 0.0) -> None:
        super().__init__(params, dict(lr=lr, betas=betas, eps=eps, weight_decay=weight_decay))

    @torch.no_grad()
    def step(self, closure=None):
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            beta1, beta2 = group["betas"]
            for p in group["params"]:
                if p.grad is None:
                    continue
                state = self.state[p]
                if not state:
                    state["step"] = 0
                    state["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
                    state["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
                state["step"] += 1
                m, v, grad = state["exp_avg"], state["exp_avg_sq"], p.grad
                m.mul_(beta1).add_(grad, alpha=1 - beta1)
                v.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
                t = state["step"]
                step_size = group["lr"] * math.sqrt(1 - beta2 ** t) / (1 - beta1 ** t)
                update = torch.mul(p, group["weight_decay"]).addcdiv_(m, v.sqrt().add_(group["eps"]))
                p.add_(update, alpha=-step_size)
        return loss


def parameter_groups(model: nn.Module, weight_decay: float) -> list[dict]:
    """[no-decay group (names containing 'bias'), decay group], trainable parameters only."""
    biases, weights = [], []
    for name, p in model.named_parameters():
        if p.requires_grad:
            (biases if "bias" in name else weights).append(p)
    return [{"params": biases, "weight_decay": 0.0}, {"params": weights, "weight_decay": weight_decay}]


def build_optimizer(model: nn.Module, config: OptimizerConfig) -> OfficialAdamW:
    return OfficialAdamW(parameter_groups(model, config.weight_decay), lr=config.lr, betas=tuple(config.betas),
                         eps=config.eps)


def epoch_lr(epoch: int, epochs: int, base_lr: float, schedule: ScheduleConfig) -> float:
    """The learning rate of 0-based ``epoch`` (see the module docstring)."""
    w = schedule.warmup_epochs
    if epoch < w:
        return schedule.warmup_init_lr + (base_lr - schedule.warmup_init_lr) * (1 - math.cos(math.pi * epoch / w)) / 2
    t_max = max(epochs - w, 1)
    return schedule.min_lr + (base_lr - schedule.min_lr) * (1 + math.cos(math.pi * (epoch - w) / t_max)) / 2


class EpochSchedule:
    """Sets every group's lr at the start of an epoch; its state is the epoch it last set."""

    def __init__(self, optimizer: Optimizer, epochs: int, base_lr: float, schedule: ScheduleConfig) -> None:
        self.optimizer, self.epochs, self.base_lr, self.schedule = optimizer, epochs, base_lr, schedule
        self.epoch = -1

    def set_epoch(self, epoch: int) -> float:
        self.epoch = epoch
        lr = epoch_lr(epoch, self.epochs, self.base_lr, self.schedule)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        return lr

    def state_dict(self) -> dict:
        return {"epoch": self.epoch, "epochs": self.epochs, "base_lr": self.base_lr}

    def load_state_dict(self, state: dict) -> None:
        self.epoch = int(state["epoch"])
        if self.epoch >= 0:
            self.set_epoch(self.epoch)
