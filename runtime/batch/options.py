"""Every option of a batch, typed: what mvo-batch's command line maps to before `run_batch` checks it."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

from mvoformer.runtime.run.options import RunOptions


class Engine(str, Enum):
    RAY = "ray"  # one Ray task per sequence, on this machine or a cluster
    LOCAL = "local"  # the same loop, one sequence after the other in this process (no Ray needed)


@dataclass(frozen=True)
class BatchOptions:
    inputs: tuple[str, ...]  # videos, folders, globs, list files; dataset roots with run.dataset
    out: Path
    # Every sequence's mvo-run options: input, intrinsics and gt are the defaults a list line or a dataset
    # overrides; the output paths are the batch's own (ignored here). threads: ORT threads per worker.
    run: RunOptions = field(default_factory=lambda: RunOptions(input=""))
    engine: Engine = Engine.RAY
    address: str | None = None  # None: a local Ray on this machine's cores; "auto", "ray://host:port"
    workers: int | None = None  # sequences at once; None: cores // threads
