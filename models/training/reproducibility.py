"""Seeds, deterministic kernels, devices and precision: what makes a run repeat bit for bit on one machine.

Randomness in a run: the model's initial weights and dropout (torch's global generator, seeded here and
saved in checkpoints), the epoch's sample order (a generator seeded by (seed, epoch)) and each sample's
augmentation (``dataset.sample_rng``: seeded by (seed, epoch, index)). Nothing else draws, so a resumed
run that restores the global generator continues the same sequence.
"""

from __future__ import annotations

import contextlib
import os
import random
import warnings
from collections.abc import Iterator
from contextlib import nullcontext

import numpy as np
import torch

from mvoformer.models.training.config import Precision, RunConfig, TorchDevice


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def set_determinism(enabled: bool) -> None:
    """Deterministic kernels where torch has them; warn-only, since a few CUDA backward kernels
    (grid_sample's) have no deterministic version and training must still run."""
    if enabled:
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")  # needed by deterministic cuBLAS
        torch.use_deterministic_algorithms(True, warn_only=True)
        torch.backends.cudnn.benchmark = False
        warnings.filterwarnings("once", message=".*does not have a deterministic implementation.*")
    else:
        torch.use_deterministic_algorithms(False)


@contextlib.contextmanager
def torch_globals_kept() -> Iterator[None]:
    """Give back torch's thread count and deterministic mode on exit: a run sets both process-wide
    (``run.threads``, ``run.deterministic``), which callers that train in-process (tests) must undo."""
    threads = torch.get_num_threads()
    deterministic = torch.are_deterministic_algorithms_enabled()
    warn_only = torch.is_deterministic_algorithms_warn_only_enabled()
    try:
        yield
    finally:
        torch.set_num_threads(threads)
        if (torch.are_deterministic_algorithms_enabled(),
                torch.is_deterministic_algorithms_warn_only_enabled()) != (deterministic, warn_only):
            torch.use_deterministic_algorithms(deterministic, warn_only=warn_only)


def epoch_generator(seed: int, epoch: int) -> torch.Generator:
    """The generator of an epoch's sample order (and of its DataLoader's worker seeds)."""
    return torch.Generator().manual_seed(seed * 100_003 + epoch)


def rng_state() -> dict:
    cuda = [s for s in torch.cuda.get_rng_state_all()] if torch.cuda.is_available() else None
    return {"torch": torch.get_rng_state(), "cuda": cuda}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    if state.get("cuda") is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def resolve_device(run: RunConfig) -> torch.device:
    if run.device is TorchDevice.CUDA and not torch.cuda.is_available():
        raise ValueError("run.device = 'cuda' but torch sees no CUDA device (use 'auto' or 'cpu')")
    if run.device is TorchDevice.CPU or (run.device is TorchDevice.AUTO and not torch.cuda.is_available()):
        return torch.device("cpu")
    return torch.device("cuda")


def autocast_dtype(precision: Precision, device: torch.device) -> torch.dtype | None:
    """The autocast dtype, or None for fp32. auto: bf16 on a CUDA device that supports it (the official
    amp_dtype), fp32 otherwise (CPU bf16 autocast is an option, not the default)."""
    cuda = device.type == "cuda"
    if precision is Precision.AUTO:
        return torch.bfloat16 if cuda and torch.cuda.is_bf16_supported() else None
    if precision is Precision.FP16 and not cuda:
        raise ValueError("run.precision = 'fp16' needs a CUDA device (use 'bf16' or 'fp32' on the CPU)")
    return {Precision.FP32: None, Precision.BF16: torch.bfloat16, Precision.FP16: torch.float16}[precision]


def autocast(device: torch.device, dtype: torch.dtype | None):
    return nullcontext() if dtype is None else torch.autocast(device.type, dtype=dtype)
