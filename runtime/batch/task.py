"""One sequence, as mvo-run runs it: the task every engine runs, in whatever process it lands.

`run_sequence` builds nothing of its own: the job's `RunOptions` go through `plan(...).execute(...)` with
the outputs in a private temporary folder, and what comes back is the files' bytes and the record
(`record.run_record`). The engine's driver writes them under --out, so a task needs no access to --out (a
cluster's nodes need to reach the inputs and the model only) and a sequence stopped half-way writes nothing
there. mvo-run's progress line and warnings go to a buffer: the warnings are kept in the record, the
progress of one sequence among hundreds is noise.
"""

from __future__ import annotations

import io
import socket
import tempfile
import time
import traceback
from collections.abc import Iterator
from contextlib import contextmanager, redirect_stderr
from dataclasses import dataclass, field, replace
from enum import Enum
from pathlib import Path

import cv2

from mvoformer.runtime.batch.layout import MOTIONS, PLOT, TRAJECTORY
from mvoformer.runtime.batch.record import run_record
from mvoformer.runtime.errors import describe
from mvoformer.runtime.run.options import RunOptions
from mvoformer.runtime.run.plan import plan
from mvoformer.runtime.run.report import warnings_to_stderr

MESSAGE_PREFIXES = ("warning: ", "note: ")  # what WarningHandler writes, as opposed to progress lines


class Status(str, Enum):
    DONE = "done"  # run now, outputs complete
    KEPT = "kept"  # complete from an earlier run, not run again
    FAILED = "failed"  # an error: one line in the report, no outputs
    INTERRUPTED = "interrupted"  # stopped by Ctrl-C before it finished: no outputs, run again next time


@dataclass(frozen=True)
class SequenceJob:
    name: str
    options: RunOptions  # mvo-run's, output paths unset (the task chooses them)
    key: dict  # what the outputs depend on (`layout.job_key`): a rerun keeps outputs with the same key


@dataclass(frozen=True)
class SequenceOutcome:
    record: dict  # summary.json for a finished sequence, the report's entry for any
    files: dict[str, bytes] = field(default_factory=dict)  # file name in the sequence folder -> content

    @property
    def name(self) -> str:
        return self.record["name"]

    @property
    def status(self) -> Status:
        return Status(self.record["status"])


def run_sequence(job: SequenceJob) -> SequenceOutcome:
    """Run ``job`` and return its outcome; errors are outcomes (FAILED), never exceptions, except Ctrl-C
    outside the tracking loop (KeyboardInterrupt), which stops the batch."""
    started = time.perf_counter()
    base = dict(_identity(job), host=socket.gethostname())
    log = io.StringIO()
    with tempfile.TemporaryDirectory(prefix="mvo-batch-") as tmp, opencv_threads(job.options.threads):
        paths = {TRAJECTORY: Path(tmp, TRAJECTORY), MOTIONS: Path(tmp, MOTIONS), PLOT: Path(tmp, PLOT)}
        options = replace(job.options, output=paths[TRAJECTORY], motions=paths[MOTIONS], plot=paths[PLOT])
        try:
            with redirect_stderr(log), warnings_to_stderr() as warnings:
                run = plan(options)
                result = run.execute(warnings)
                record = run_record(run, result)
        except (ValueError, OSError) as error:  # bad input: mvo-run's one-line error
            return _failed(base, describe(error), _messages(log))
        except Exception as error:  # noqa: BLE001 - a bug: the batch goes on, the traceback is in the report
            return _failed(base, f"internal error: {type(error).__name__}: {describe(error)}", _messages(log),
                           traceback.format_exc())
        record.update(base, files={"trajectory": TRAJECTORY, "motions": MOTIONS, "plot": PLOT},
                      messages=_messages(log), wall_seconds=time.perf_counter() - started)
        if result.interrupted:
            return SequenceOutcome(dict(record, status=Status.INTERRUPTED.value))
        if result.error is not None:  # mid-stream: mvo-run keeps the partial files, a batch reruns it
            return SequenceOutcome(dict(record, status=Status.FAILED.value))
        files = {name: path.read_bytes() for name, path in paths.items()}
    return SequenceOutcome(dict(record, status=Status.DONE.value), files)


def failed_outcome(job: SequenceJob, message: str) -> SequenceOutcome:
    """The outcome of a job whose task did not return one (its worker died, its node was lost)."""
    return _failed(_identity(job), message, [])


def _identity(job: SequenceJob) -> dict:
    return {"name": job.name, "input": job.options.input, "job": job.key}


def _failed(base: dict, message: str, messages: list[str], trace: str | None = None) -> SequenceOutcome:
    record = dict(base, status=Status.FAILED.value, error=message, messages=messages)
    if trace is not None:
        record["traceback"] = trace
    return SequenceOutcome(record)


@contextmanager
def opencv_threads(threads: int | None) -> Iterator[None]:
    """OpenCV's pool (DIS flow) sized like onnxruntime's, so workers x threads stays within the cores; the
    process's setting comes back after (the local engine runs in the caller's process). DIS gives the same
    flow for any thread count."""
    previous = cv2.getNumThreads()
    if threads:
        cv2.setNumThreads(threads)
    try:
        yield
    finally:
        cv2.setNumThreads(previous)


def _messages(log: io.StringIO) -> list[str]:
    """The warnings and notes, each once (in the local engine the command's own handler writes them too)."""
    return list(dict.fromkeys(line for line in log.getvalue().splitlines() if line.startswith(MESSAGE_PREFIXES)))
