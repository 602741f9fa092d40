"""A run's last step: with ground truth, the evaluation table (as mvo-eval computes it); then the plot."""

from __future__ import annotations

from pathlib import Path

from mvoformer.runtime.evaluation import EvaluationConfig, EvaluationError, compare, format_table
from mvoformer.runtime.trajectory import Trajectory


def evaluate_and_plot(est: Trajectory, gt: Trajectory | None, gt_name: str | None, est_name: str,
                      plot: Path | None, t_max_diff: float) -> list[str]:
    """The report's lines: ATE after Sim(3) alignment, RPE, ... against ``gt``; the plot written to ``plot``."""
    lines: list[str] = []
    comparison = summary = None
    if gt is not None:
        try:
            comparison = compare(est, gt, EvaluationConfig(t_max_diff=t_max_diff))
        except EvaluationError as error:
            lines.append(f"evaluation:    not computed: {error}")
        else:
            s = summary = comparison.summary()
            lines.append(f"evaluation:    ATE rmse {s['ate']['rmse']:.4f} m after Sim(3) alignment "
                         f"(scale {s['alignment']['scale']:.4f}), {s['matched']} poses matched to {gt_name}")
            lines.append("\n" + format_table(s, est_name, gt_name or "ground truth"))
    if plot is not None:
        from mvoformer.runtime.evaluation.plot import plot_trajectories

        if comparison is not None:
            title = f"ATE rmse {summary['ate']['rmse']:.4f} m (sim3, {len(comparison.ate)} poses)"
            plot_trajectories(plot, comparison.gt.positions, [(Path(est_name).name, comparison.est_aligned.positions)],
                              title=title)
        else:
            plot_trajectories(plot, None, [(Path(est_name).name, est.positions)],
                              title=f"{Path(est_name).name} ({len(est)} poses)")
        lines.append(f"plot:          {plot}")
    return lines
