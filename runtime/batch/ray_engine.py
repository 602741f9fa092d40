"""The batch on Ray: one task per sequence, at most ``workers`` in flight, each reserving ``threads`` CPUs.

Ray is imported here only (the ``batch`` extra). Without an address a local Ray is started on this
process's cores and shut down at the end; with ``--address`` (``auto``, ``ray://host:port``) the batch
joins that cluster and leaves it running; a Ray already initialised by the caller (a test, a notebook) is
used as it is. Ray's worker processes live for the whole batch, so each imports the runtime and opens the
model's sessions once (`motion.network` keeps them per process); the CPU reservation makes Ray place at
most ``cores // threads`` tasks on a machine. Tasks get the model directory as a path: every task on a
machine reads the same files (one copy in the page cache), nothing is shipped per task; a cluster needs
that path on every node. Ctrl-C in the driver cancels the running tasks (a KeyboardInterrupt in each,
which stops its tracking loop).
"""

from __future__ import annotations

import logging
import socket
import time
from collections.abc import Iterable, Iterator

from mvoformer.runtime.batch.engines import available_cores, plan_workers
from mvoformer.runtime.batch.options import Engine
from mvoformer.runtime.batch.task import SequenceJob, SequenceOutcome, failed_outcome, run_sequence
from mvoformer.runtime.errors import InputError

RAY_MISSING = ("mvo-batch runs on Ray, which is not installed here: pip install 'mvoformer[batch]' "
               "(or --engine local: the same loop in one process)")
RETRIES = 1  # a task whose worker or node died is tried once more; a deterministic crash costs one retry
CONNECT_TIMEOUT_S = 10.0


def import_ray():
    """The ray module, or the one-line error that says how to get it."""
    try:
        import ray
    except ImportError:
        raise InputError(RAY_MISSING) from None
    return ray


def _answers(address: str) -> None:
    """Ray retries a head that does not answer for ever, so its port is tried first: a wrong --address is one
    line, not a hang. ``auto`` is Ray's to resolve (it says when no cluster runs here)."""
    host, _, port = address.split("://", 1)[-1].rpartition(":")
    if not host or not port.isdigit():
        return  # not host:port: Ray's own parsing says what is wrong
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as error:
        raise InputError(f"--address {address}: nothing answers at {host}:{port} ({error.strerror or error})") from None


class RayEngine:
    name = Engine.RAY.value

    def __init__(self, address: str | None, workers: int | None, threads: int | None):
        self._ray = ray = import_ray()
        self.address = address
        t0 = time.perf_counter()
        self.started_here = not ray.is_initialized()
        if self.started_here:
            quiet = {"log_to_driver": False, "logging_level": logging.WARNING}  # tasks keep their own messages
            try:
                if address is None:
                    ray.init(num_cpus=available_cores(), include_dashboard=False, **quiet)
                else:
                    _answers(address)
                    ray.init(address=address, **quiet)
            except ConnectionError as error:
                raise InputError(f"--address {address}: cannot connect to Ray ({error})") from None
        self.startup_seconds = time.perf_counter() - t0
        nodes = [n for n in ray.nodes() if n.get("Alive")]
        node_cores = max(int(n.get("Resources", {}).get("CPU", 0)) for n in nodes)
        cores = int(ray.cluster_resources().get("CPU", 0))
        self.workers, self.threads = plan_workers(cores, node_cores, workers, threads)
        self.nodes = len(nodes)
        self._task = ray.remote(run_sequence).options(num_cpus=self.threads, max_retries=RETRIES)

    def run(self, jobs: Iterable[SequenceJob]) -> Iterator[SequenceOutcome]:
        ray, queue, pending = self._ray, iter(jobs), {}
        try:
            while True:
                while len(pending) < self.workers and (job := next(queue, None)) is not None:
                    pending[self._task.remote(job)] = job
                if not pending:
                    return
                (ref,), _ = ray.wait(list(pending), num_returns=1)
                job = pending.pop(ref)
                try:
                    outcome = ray.get(ref)
                except ray.exceptions.RayError as error:  # the worker died, the node was lost
                    first = next(iter(str(error).splitlines()), "")
                    outcome = failed_outcome(job, f"ray: {type(error).__name__}: {first}")
                yield outcome
        finally:  # Ctrl-C, or the driver stopped early: the running tasks stop after their current frame
            for ref in pending:
                ray.cancel(ref)

    def describe(self) -> dict:
        return {"name": self.name, "address": self.address, "nodes": self.nodes, "workers": self.workers,
                "threads": self.threads, "startup_seconds": self.startup_seconds}

    def close(self) -> None:
        if self.started_here:
            self._ray.shutdown()
