"""A run's last step: with ground truth, the evaluation table (as mvo-eval computes it); then the plot."""

from __future__ import annotations

from pathlib import Path

from mvoformer.runtime.evaluation import Comparison, EvaluationConfig, EvaluationError, compare, format_table
from mvoformer.runtime.evaluation.figures import write_plot
from mvoformer.runtime.trajectory import Trajectory


def evaluate_and_plot(est: Trajectory, gt: Trajectory | None, gt_name: str | None, est_name: str,
                      plot: Path | None, t_max_diff: float) -> tuple[list[str], Comparison | None]:
    """The report's lines (the evaluation table against ``gt``: ATE after Sim(3) alignment, RPE, ...; the
    plot written to ``plot``) and the comparison they come from (None without ground truth)."""
    lines: list[str] = []
    comparison = None
    if gt is not None:
        try:
            comparison = compare(est, gt, EvaluationConfig(t_max_diff=t_max_diff))
        except EvaluationError as error:
            lines.append(f"evaluation:    not computed: {error}")
        else:
            lines.append("\n" + format_table(comparison.summary(), est_name, gt_name or "ground truth"))
    if plot is not None:
        if comparison is not None:
            ate = comparison.summary()["ate"]["rmse"]
            title = f"{Path(est_name).name}: ATE rmse {ate:.4f} m (Sim(3), {len(comparison.ate)} poses)"
        else:
            title = f"{Path(est_name).name} ({len(est)} poses, no ground truth)"
        write_plot(plot, est, comparison, title)
        lines.append(f"plot:          {plot}")
    return lines, comparison
