"""Where the sequences run: `LocalEngine` (this process, one after the other) or `RayEngine` (ray_engine.py).

Both run `task.run_sequence` on `SequenceJob`s and yield each `SequenceOutcome` as it finishes; the driver
writes the outputs. ``workers x threads`` never exceeds the cores (`plan_workers`): visual odometry is
sequential per sequence, so a machine is filled with sequences side by side, each on a few onnxruntime
(and OpenCV) threads, rather than one sequence on every core.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterable, Iterator

from mvoformer.runtime.batch.options import BatchOptions, Engine
from mvoformer.runtime.batch.task import SequenceJob, SequenceOutcome, run_sequence
from mvoformer.runtime.errors import InputError

log = logging.getLogger("mvoformer")


def available_cores() -> int:
    """The cores this process may run on (a container's or taskset's limit, not the machine's)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def plan_workers(cores: int, node_cores: int, workers: int | None, threads: int | None) -> tuple[int, int]:
    """(sequences at once, threads each) for ``cores`` in all, at most ``node_cores`` on one machine.

    Without --threads every worker gets an equal share of the cores; without --workers there are as many
    workers as the threads allow. More workers than ``cores // threads`` would only queue: capped, said.
    """
    if workers is not None and workers < 1:
        raise InputError(f"--workers must be at least 1, got {workers}")
    if threads is not None and threads < 1:
        raise InputError(f"--threads must be at least 1, got {threads}")
    if threads is None:
        threads = max(1, node_cores // min(workers or node_cores, node_cores))
    if threads > node_cores:
        raise InputError(f"--threads {threads} is more than the {node_cores} cores of the largest machine: no "
                         "worker could start")
    fit = max(1, cores // threads)
    if workers is not None and workers > fit:
        log.info("--workers %d x --threads %d is more than the %d cores: %d sequences run at once", workers,
                 threads, cores, fit)
    return min(workers or fit, fit), threads


class LocalEngine:
    """The batch loop in this process, one sequence at a time on ``threads`` threads (default: every core)."""

    name = Engine.LOCAL.value
    startup_seconds = 0.0

    def __init__(self, workers: int | None, threads: int | None):
        if workers not in (None, 1):
            log.info("--engine local runs one sequence at a time: --workers %d is ignored", workers)
        cores = available_cores()
        self.workers, self.threads = plan_workers(cores, cores, 1, threads)

    def run(self, jobs: Iterable[SequenceJob]) -> Iterator[SequenceOutcome]:
        for job in jobs:
            yield run_sequence(job)

    def describe(self) -> dict:
        return {"name": self.name, "workers": self.workers, "threads": self.threads}

    def close(self) -> None:
        pass


def check_engine(options: BatchOptions) -> None:
    """What can be known before the engine starts: Ray is installed where it is asked for."""
    if options.engine is Engine.LOCAL and options.address is not None:
        raise InputError("--address needs --engine ray")
    if options.engine is Engine.RAY:
        from mvoformer.runtime.batch.ray_engine import import_ray

        import_ray()


def start_engine(options: BatchOptions):
    """The engine the options name, started (for Ray: connected or launched, which takes seconds)."""
    if options.engine is Engine.LOCAL:
        return LocalEngine(options.workers, options.run.threads)
    from mvoformer.runtime.batch.ray_engine import RayEngine

    return RayEngine(options.address, options.workers, options.run.threads)
