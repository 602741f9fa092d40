"""A run as JSON: what `RunPlan.execute` did, from the plan and its result (``mvo-run --json`` and each
sequence's summary.json of mvo-batch).

The evaluation is mvo-eval's on the trajectory file as written (`compare` with the run's ``--t-max-diff``
against the run's ground truth), so the figures are those ``mvo-eval TRAJ GT`` prints. Files without
timestamps (``--format kitti|tartanair``) pair with the ground truth by index, as in mvo-eval.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING

from mvoformer.runtime.errors import describe
from mvoformer.runtime.evaluation import EvaluationConfig, EvaluationError, compare
from mvoformer.runtime.output_paths import STDOUT
from mvoformer.runtime.run.report import RunResult
from mvoformer.runtime.trajectory import read_trajectory
from mvoformer.runtime.version import package_version

if TYPE_CHECKING:  # the plan writes records: a type only, no import cycle
    from mvoformer.runtime.run.plan import RunPlan


def run_record(plan: RunPlan, result: RunResult) -> dict:
    """JSON-ready: input, model, options, frames, time and FPS, ms per call of each stage, the back end,
    the files, the evaluation (None without ground truth; ``{"error": ...}`` where it cannot be computed)."""
    o, src, odometry, spec = plan.options, plan.input, plan.odometry, plan.spec
    return {
        "mvoformer": package_version(),
        "input": src.source,
        "kind": src.kind,
        "model": {"path": str(spec.path), "configuration": spec.configuration.value,
                  "flow_source": spec.flow_source.value, "input_size": list(spec.input_size)},
        "options": {k: _plain(v) for k, v in asdict(o).items()},
        "frames": result.frames,
        "motions": result.motions,
        "corrupt_frames_skipped": result.skipped,
        "frames_dropped": result.dropped,
        "seconds": result.seconds,
        "fps": result.fps,
        "interrupted": result.interrupted,
        "error": None if result.error is None else describe(result.error),
        "stages_ms_per_call": dict(sorted(odometry.times.ms_per_call().items())),
        "providers": odometry.providers,
        "backend": odometry.stage.summary(),
        "header": plan.header(),
        "files": {"trajectory": str(plan.output), "motions": None if o.motions is None else str(o.motions),
                  "plot": None if o.plot is None else str(o.plot)},
        "ground_truth": src.ground_truth_source,
        "evaluation": _evaluation(plan, result),
    }


def _plain(value):
    """An option's value as JSON has it (enums by value, paths as strings)."""
    return getattr(value, "value", None) if isinstance(value, Enum) else str(value) if isinstance(value, Path) else value


def _evaluation(plan: RunPlan, result: RunResult) -> dict | None:
    gt = plan.input.ground_truth
    if gt is None or result.frames < 2:
        return None
    if plan.output == STDOUT:  # no file to read back: the run's own evaluation
        return None if result.comparison is None else result.comparison.summary()
    try:
        estimate = read_trajectory(plan.output, plan.options.fmt.value)
        return compare(estimate, gt, EvaluationConfig(t_max_diff=plan.options.t_max_diff)).summary()
    except EvaluationError as error:
        return {"error": str(error)}


def write_record(path: Path, record: dict) -> None:
    Path(path).write_text(json.dumps(record, indent=1) + "\n")
