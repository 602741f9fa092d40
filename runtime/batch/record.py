"""A run as JSON: what `RunPlan.execute` did, from the plan and its result (mvo-batch's per-sequence
summary; mvo-run can write the same record).

The evaluation is mvo-eval's on the trajectory file as written (`compare` with the run's ``--t-max-diff``
against the run's ground truth), so the figures are those ``mvo-eval TRAJ GT`` prints. Files without
timestamps (``--format kitti|tartanair``) pair with the ground truth by index, as in mvo-eval.
"""

from __future__ import annotations

from mvoformer.runtime.errors import describe
from mvoformer.runtime.evaluation import EvaluationConfig, EvaluationError, compare
from mvoformer.runtime.run.plan import RunPlan
from mvoformer.runtime.run.report import RunResult
from mvoformer.runtime.trajectory import read_trajectory
from mvoformer.runtime.version import package_version


def run_record(plan: RunPlan, result: RunResult) -> dict:
    """JSON-ready: input, frames, time and FPS, ms per call of each stage, the back end, the files, the
    evaluation (None without ground truth; ``{"error": ...}`` where it cannot be computed)."""
    o, src, odometry = plan.options, plan.input, plan.odometry
    return {
        "mvoformer": package_version(),
        "input": src.source,
        "kind": src.kind,
        "frames": result.frames,
        "motions": result.motions,
        "corrupt_frames_skipped": result.skipped,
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


def _evaluation(plan: RunPlan, result: RunResult) -> dict | None:
    gt = plan.input.ground_truth
    if gt is None or result.frames < 2:
        return None
    try:
        estimate = read_trajectory(plan.output, plan.options.fmt.value)
        return compare(estimate, gt, EvaluationConfig(t_max_diff=plan.options.t_max_diff)).summary()
    except EvaluationError as error:
        return {"error": str(error)}
