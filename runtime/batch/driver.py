"""mvo-batch's use case: `run_batch(options)` lists the sequences, keeps the complete ones, runs the rest on
the engine, writes each as it finishes and the report at the end.

Checked before any engine starts (one-line errors, nothing written): the inputs, the model directory, --out
and the worker counts. A sequence that fails is one entry in the report and the others go on. Ctrl-C (the
first one) stops the batch: every finished sequence is written, the running ones are cancelled and will run
again next time, the report says which is which. A rerun with every sequence complete starts no engine.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path

from mvoformer.runtime.backend import check_view
from mvoformer.runtime.batch.engines import check_engine, start_engine
from mvoformer.runtime.batch.inputs import list_sequences
from mvoformer.runtime.batch.layout import OutputFolder, job_key
from mvoformer.runtime.batch.listfile import absolute_intrinsics
from mvoformer.runtime.batch.options import BatchOptions
from mvoformer.runtime.batch.progress import BatchProgress
from mvoformer.runtime.batch.report import batch_report, format_table
from mvoformer.runtime.batch.sequence import Sequence
from mvoformer.runtime.batch.task import SequenceJob, Status
from mvoformer.runtime.contract import MANIFEST_NAME
from mvoformer.runtime.model_dir import load_model_dir, sha256_file
from mvoformer.runtime.run.options import RunOptions
from mvoformer.runtime.version import package_version


@dataclass(frozen=True)
class BatchResult:
    report: dict  # what report.json holds
    table: str  # the report as printed

    @property
    def interrupted(self) -> bool:
        return self.report["interrupted"]

    @property
    def failed(self) -> int:
        return self.report["counts"][Status.FAILED.value]


def run_batch(options: BatchOptions) -> BatchResult:
    started, t0 = datetime.now(timezone.utc), time.perf_counter()
    check_view(options.run.track_view, options.run.backend)  # a bad value fails the batch, not every sequence
    sequences = list_sequences(list(options.inputs), options.run.dataset)
    model = Path(os.path.abspath(options.run.model)) if options.run.model is not None else None
    spec = load_model_dir(model)  # a broken model directory fails the batch, not every sequence
    model_sha = sha256_file(spec.path / MANIFEST_NAME)
    check_engine(options)
    out = OutputFolder(options.out)
    jobs = [_job(s, replace(options.run, model=model), model_sha) for s in sequences]
    records: dict[str, dict] = {}
    for job in jobs:
        kept = out.kept(job.name, job.key)
        if kept is not None:
            records[job.name] = dict(kept, status=Status.KEPT.value)
        else:
            out.discard_partial(job.name)
    todo = [j for j in jobs if j.name not in records]
    engine, run_seconds, interrupted = _run(options, todo, out, records) if todo else (None, 0.0, False)
    ordered = [records.get(j.name) or {"name": j.name, "input": j.options.input, "status": Status.INTERRUPTED.value}
               for j in jobs]
    frames = sum(r.get("frames", 0) for r in ordered if r["status"] == Status.DONE.value)
    report = batch_report(ordered, command="mvo-batch", mvoformer=package_version(), out=str(options.out),
                          started=started.isoformat(timespec="seconds"), wall_seconds=time.perf_counter() - t0,
                          run_seconds=run_seconds, engine=engine, model=str(spec.path), frames_run=frames,
                          frames_per_second=frames / run_seconds if run_seconds > 0 else 0.0, interrupted=interrupted)
    path = out.write_report(report)
    return BatchResult(report, format_table(report) + "\n" + _total_line(report, path))


def _run(options: BatchOptions, todo: list[SequenceJob], out: OutputFolder, records: dict[str, dict]
         ) -> tuple[dict | None, float, bool]:
    """Start the engine, run ``todo``, write each finished sequence, fill ``records``; -> (the engine as
    the report describes it, seconds after its start-up, whether Ctrl-C stopped it)."""
    progress = BatchProgress(len(records) + len(todo), len(records))
    engine, interrupted = None, False
    try:
        engine = start_engine(options)
        progress.start = time.perf_counter()  # the rate counts tracking, not the engine's start-up
        progress.draw()
        for outcome in engine.run([replace(j, options=replace(j.options, threads=engine.threads)) for j in todo]):
            if outcome.status is Status.INTERRUPTED:  # the local engine: Ctrl-C inside the tracking loop
                interrupted = True
                break
            if outcome.status is Status.DONE:
                out.commit(outcome.name, outcome.record, outcome.files)
            records[outcome.name] = outcome.record
            progress.finished(outcome.name, outcome.record.get("frames", 0), outcome.record.get("error"))
    except KeyboardInterrupt:
        interrupted = True
    finally:
        stopped = time.perf_counter()  # before Ray's shutdown, which is start-up's counterpart
        progress.clear()
        if engine is not None:
            engine.close()
    return (engine.describe() if engine is not None else None), stopped - progress.start, interrupted


def _job(sequence: Sequence, run: RunOptions, model_sha: str) -> SequenceJob:
    """The sequence's mvo-run options: the command's, with the list line's or the dataset's calibration and
    ground truth, every path absolute (a task may run elsewhere), the outputs left to the task."""
    intrinsics = sequence.intrinsics or absolute_intrinsics(Path.cwd(), run.intrinsics)
    options = replace(run, input=sequence.input, intrinsics=intrinsics,
                      gt=Path(sequence.gt) if sequence.gt else None, output=None, motions=None, plot=None)
    return SequenceJob(sequence.name, options, job_key(options, model_sha))


def _total_line(report: dict, path: Path) -> str:
    c, engine = report["counts"], report["engine"]
    start = f", start-up {engine['startup_seconds']:.1f} s" if engine and engine.get("startup_seconds") else ""
    return (f"{c['sequences']} sequences: {c['done']} done, {c['kept']} kept, {c['failed']} failed, "
            f"{c['interrupted']} interrupted; {report['frames_run']} frames in {report['wall_seconds']:.1f} s "
            f"({report['frames_per_second']:.1f} frames/s{start}); report: {path}")
