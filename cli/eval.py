"""mvo-eval REF EST: ATE / RPE / KITTI metrics of a trajectory against ground truth, as evo computes them,
its files in evo's order (``evo_ape tum REF EST``): the reference first.

Examples:
  mvo-eval groundtruth.txt est.txt                       # formats detected, Sim(3) alignment for the ATE
  mvo-eval 00.txt est.txt --align se3 --delta 100 --delta-unit m --plot traj.png --json res.json
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from mvoformer.cli.common import VERSION_OPTION, Command, command_app, run_app
from mvoformer.runtime.errors import one_line_errors
from mvoformer.runtime.evaluation.alignment import Alignment
from mvoformer.runtime.evaluation.evaluate import DeltaUnit
from mvoformer.runtime.trajectory import TrajectoryFormat

app = command_app("Evaluate an estimated trajectory against ground truth (ATE, RPE, KITTI t_rel/r_rel).")


@app.command(cls=Command, name="mvo-eval")
@one_line_errors
def evaluate_files(
    ref: Path = typer.Argument(..., help="Reference (ground truth): a TUM, KITTI, TartanAir or EuRoC csv file, or "
                               "a dataset folder (KITTI, TUM RGB-D, TartanAir, EuRoC: its camera ground truth)."),
    est: Path = typer.Argument(..., help="Estimated trajectory (TUM, KITTI or TartanAir file)."),
    format_ref: Optional[TrajectoryFormat] = typer.Option(
        None, "--format-ref", "--format-gt", help="Format of REF (detected from the content if not given)."),
    format_est: Optional[TrajectoryFormat] = typer.Option(
        None, "--format-est", help="Format of EST (detected from the content if not given)."),
    align: Alignment = typer.Option(Alignment.SIM3, "--align", help="Umeyama alignment of EST onto REF for the ATE "
                                    "(evo_ape -as, -a, none)."),
    tartanvo_scale: bool = typer.Option(
        False, "--tartanvo-scale", help="Rescale each estimated motion to the REF motion norm first (TartanVO)."),
    t_max_diff: float = typer.Option(0.01, "--t-max-diff", help="Max timestamp difference for association (s)."),
    delta: float = typer.Option(1.0, "--delta", help="RPE pair distance."),
    delta_unit: DeltaUnit = typer.Option(DeltaUnit.FRAMES, "--delta-unit", help="Unit of --delta."),
    rpe_aligned: bool = typer.Option(False, "--rpe-aligned", help="RPE on the aligned estimate (evo_rpe with "
                                     "--align's flags); default: on the estimate as it is (plain evo_rpe)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Write a top-down PNG of the aligned trajectories."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the results (and per-frame errors) as JSON."),
    version: bool = VERSION_OPTION,
) -> None:
    """Print a table of ATE, rotation error, RPE and (for paths over 100 m) KITTI t_rel / r_rel of EST against
    REF, in evo's order (evo_ape tum REF EST)."""
    from mvoformer.runtime.evaluation.evaluate import EvaluationConfig, compare
    from mvoformer.runtime.evaluation.report import format_table
    from mvoformer.runtime.output_paths import check_outputs
    from mvoformer.runtime.trajectory import read_trajectory

    config = EvaluationConfig(align=align, t_max_diff=t_max_diff, delta=delta, delta_unit=delta_unit,
                              tartanvo_scale=tartanvo_scale, rpe_aligned=rpe_aligned)
    gt_traj, gt_files = _read_reference(ref, format_ref)
    check_outputs({"--plot": plot, "--json": json_out}, {"the REF file": gt_files, "the EST file": [est]})
    est_traj = read_trajectory(est, format_est)
    comparison = compare(est_traj, gt_traj, config)
    summary = comparison.summary(per_frame=json_out is not None)  # the table ignores the per-frame part
    typer.echo(format_table(summary, str(est), str(ref)))
    if json_out is not None:
        record = dict(summary, est_file=str(est), gt_file=str(ref))
        json_out.write_text(json.dumps(record, indent=2) + "\n")
        typer.echo(f"results:       {json_out}")
    if plot is not None:
        from mvoformer.runtime.evaluation.plot import plot_trajectories

        title = f"ATE rmse {summary['ate']['rmse']:.4f} m ({align.value}, {summary['matched']} poses)"
        plot_trajectories(plot, comparison.gt.positions, [(est.name, comparison.est_aligned.positions)], title=title)
        typer.echo(f"plot:          {plot}")


def _read_reference(path: Path, fmt: Optional[TrajectoryFormat]):
    """A trajectory file, or a dataset folder's ground truth (EuRoC's moved to cam0 by T_BS, KITTI stamped),
    and the files that were read for it."""
    from mvoformer.runtime.trajectory import read_trajectory

    if not path.is_dir():
        return read_trajectory(path, fmt), [path]
    from mvoformer.runtime.datasets import DatasetError, read_dataset

    sequence = read_dataset(path)
    if sequence.ground_truth is None:
        raise DatasetError(f"{path}: this {sequence.kind.value} folder has no ground truth")
    return sequence.ground_truth, [*sequence.sources, *sequence.frames]


def main() -> None:
    run_app(app)


if __name__ == "__main__":
    main()
