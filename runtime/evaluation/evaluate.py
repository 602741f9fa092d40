"""One evaluation of an estimate against ground truth, as evo_ape / evo_rpe and the KITTI devkit do it.

Steps: bring the estimate to the ground truth's convention (camera <-> NED) where both are known;
associate (nearest timestamp within ``t_max_diff``, evo's algorithm, or by index); optionally rescale
every estimated motion to the GT motion norm (TartanVO protocol); align (Umeyama Sim(3) by default,
SE(3) or none); then ATE (APE translation part), per-frame rotation error, RPE (translation and
rotation, pairs picked on the estimate as evo does) and KITTI t_rel / r_rel where the GT path is at least
100 m long. The RPE is computed on the estimate as it is, as plain ``evo_rpe`` does (the defaults of
``evo_ape -as`` and ``evo_rpe`` are the defaults here); with ``rpe_aligned`` on the aligned estimate,
as ``evo_rpe`` with the alignment's flags (``-as`` for Sim(3)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from mvoformer.runtime.evaluation import metrics
from mvoformer.runtime.evaluation.alignment import Alignment, Similarity, align
from mvoformer.runtime.evaluation.association import Association, associate, duplicate_timestamps
from mvoformer.runtime.evaluation.errors import EvaluationError
from mvoformer.runtime.evaluation.kitti import KITTI_LENGTHS, KITTI_STEP, kitti_metrics
from mvoformer.runtime.evaluation.statistics import error_statistics
from mvoformer.runtime.evaluation.tartanvo import rescale_to_gt_motion
from mvoformer.runtime.limits import check_tolerance
from mvoformer.runtime.trajectory import Convention, Trajectory


class DeltaUnit(str, Enum):
    FRAMES = "frames"
    METRES = "m"


@dataclass(frozen=True)
class EvaluationConfig:
    align: Alignment = Alignment.SIM3
    t_max_diff: float = 0.01  # s, evo's default
    t_offset: float = 0.0  # s, added to the estimate's timestamps
    delta: float = 1.0  # RPE pair distance
    delta_unit: DeltaUnit = DeltaUnit.FRAMES
    tartanvo_scale: bool = False  # rescale each estimated motion to the GT motion norm
    rpe_aligned: bool = False  # RPE on the aligned estimate (evo_rpe -a / -as) rather than as it is
    kitti_lengths: tuple[float, ...] = KITTI_LENGTHS
    kitti_step: int = KITTI_STEP

    def __post_init__(self) -> None:
        object.__setattr__(self, "align", Alignment(self.align))
        object.__setattr__(self, "delta_unit", DeltaUnit(self.delta_unit))
        if self.delta_unit is DeltaUnit.FRAMES and not (math.isfinite(self.delta) and self.delta >= 1
                                                        and self.delta == int(self.delta)):
            raise EvaluationError(f"--delta in frames must be a positive integer, got {self.delta:g}")
        if self.delta_unit is DeltaUnit.METRES and not 0 < self.delta < math.inf:
            raise EvaluationError(f"--delta in metres must be positive and finite, got {self.delta:g}")
        check_tolerance(self.t_max_diff)


@dataclass(frozen=True, eq=False)
class Comparison:
    """Everything one evaluation computed; `summary` is its JSON-ready digest.

    gt, est: the matched poses (M of each, est in the GT's convention, before alignment);
    est_aligned: after the optional per-frame rescale and the alignment; ate (M,) m;
    rotation_deg (M,); rpe_pairs (P, 2); rpe_trans (P,) m; rpe_rot_deg (P,).
    """

    config: EvaluationConfig
    association: Association
    est_poses: int
    gt_poses: int
    gt: Trajectory
    est: Trajectory
    est_aligned: Trajectory
    alignment: Similarity
    ate: np.ndarray
    rotation_deg: np.ndarray
    rpe_pairs: np.ndarray
    rpe_trans: np.ndarray
    rpe_rot_deg: np.ndarray
    kitti: dict | None
    warnings: tuple[str, ...] = field(default=())

    def summary(self, per_frame: bool = False) -> dict:
        c = self.config
        out = {
            "matched": len(self.association),
            "est_poses": self.est_poses,
            "gt_poses": self.gt_poses,
            "association": self.association.by,
            "t_max_diff": self.association.max_diff,
            "convention": self.gt.convention,
            "alignment": {
                "method": c.align.value,
                "scale": self.alignment.scale,
                "rotation": self.alignment.rotation.tolist(),
                "translation": self.alignment.translation.tolist(),
            },
            "tartanvo_scale": c.tartanvo_scale,
            "gt_path_length": _path_length(self.gt.positions),
            "ate": error_statistics(self.ate),
            "rotation_deg": error_statistics(self.rotation_deg),
            "rpe": None,
            "kitti": self.kitti,
            "warnings": list(self.warnings),
        }
        if len(self.rpe_pairs):
            out["rpe"] = {
                "delta": c.delta,
                "delta_unit": c.delta_unit.value,
                "aligned": c.rpe_aligned,
                "pairs": int(len(self.rpe_pairs)),
                "trans": error_statistics(self.rpe_trans),
                "rot_deg": error_statistics(self.rpe_rot_deg),
            }
        if per_frame:
            stamps = self.gt.timestamps
            out["per_frame"] = {
                "timestamps": None if stamps is None else stamps.tolist(),
                "gt_indices": self.association.gt_indices.tolist(),
                "est_indices": self.association.est_indices.tolist(),
                "ate": self.ate.tolist(),
                "rotation_deg": self.rotation_deg.tolist(),
            }
        return out


def _path_length(positions: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(positions, axis=0), axis=1)))


def _same_convention(est: Trajectory, gt: Trajectory) -> tuple[Trajectory, list[str]]:
    if est.convention == gt.convention or Convention.UNKNOWN.value in (est.convention, gt.convention):
        return est, []
    try:
        return est.to_convention(gt.convention), []
    except ValueError:
        return est, [f"the estimate is in the '{est.convention}' convention and the ground truth in "
                     f"'{gt.convention}': rotation and RPE errors mix frames"]


def compare(est: Trajectory, gt: Trajectory, config: EvaluationConfig | None = None) -> Comparison:
    """Evaluate ``est`` against ``gt``; raises `EvaluationError` with a one-line message on bad input."""
    config = config or EvaluationConfig()
    for name, traj in (("estimate", est), ("ground truth", gt)):
        if len(traj) < 2:
            raise EvaluationError(f"the {name} has {len(traj)} pose; an evaluation needs at least 2")
    est, warnings = _same_convention(est, gt)
    for name, traj in (("estimate", est), ("ground truth", gt)):
        repeated = duplicate_timestamps(traj.timestamps)
        if repeated:
            warnings.append(f"the {name} has {repeated} duplicate timestamp{'s' if repeated != 1 else ''}: "
                            "poses at one time cannot be told apart in the association")
    assoc = associate(est, gt, config.t_max_diff, config.t_offset)
    if len(assoc) < 2:
        raise EvaluationError(f"only {len(assoc)} pose pair matched; an evaluation needs at least 2")
    gt_m, est_m = gt.subset(assoc.gt_indices), est.subset(assoc.est_indices)
    est_poses = est_m.poses
    if config.tartanvo_scale:
        est_poses = rescale_to_gt_motion(est_poses, gt_m.poses)
    sim = align(est_poses[:, :3, 3], gt_m.positions, config.align)
    aligned = sim.apply_poses(est_poses)

    relative = aligned if config.rpe_aligned else est_poses
    if config.delta_unit is DeltaUnit.FRAMES:
        pairs = metrics.pairs_by_frames(len(relative), int(config.delta))
    else:
        pairs = metrics.pairs_by_path(relative[:, :3, 3], float(config.delta))
    if len(pairs):
        rpe_t, rpe_r = metrics.relative_errors(relative, gt_m.poses, pairs)
    else:
        rpe_t = rpe_r = np.zeros(0)
        warnings.append(f"no RPE pairs {config.delta:g} {config.delta_unit.value} apart "
                        f"(estimate path {_path_length(relative[:, :3, 3]):.3f} m, {len(relative)} poses)")
    return Comparison(
        config=config, association=assoc, est_poses=len(est), gt_poses=len(gt), gt=gt_m, est=est_m,
        est_aligned=est_m.with_poses(aligned), alignment=sim,
        ate=metrics.position_errors(aligned, gt_m.poses),
        rotation_deg=metrics.rotation_errors_deg(aligned, gt_m.poses),
        rpe_pairs=pairs, rpe_trans=rpe_t, rpe_rot_deg=rpe_r,
        kitti=kitti_metrics(aligned, gt_m.poses, config.kitti_lengths, config.kitti_step),
        warnings=tuple(warnings),
    )


def evaluate(est: Trajectory, gt: Trajectory, *, align: str = "sim3", t_max_diff: float = 0.01,
             t_offset: float = 0.0, delta: float = 1.0, delta_unit: str = "frames",
             tartanvo_scale: bool = False, rpe_aligned: bool = False, per_frame: bool = False) -> dict:
    """Evaluate and return the JSON-ready summary (see `Comparison.summary`)."""
    config = EvaluationConfig(align=align, t_max_diff=t_max_diff, t_offset=t_offset, delta=delta,
                              delta_unit=delta_unit, tartanvo_scale=tartanvo_scale, rpe_aligned=rpe_aligned)
    return compare(est, gt, config).summary(per_frame=per_frame)
