"""Umeyama alignment of an estimate onto the ground truth: Sim(3) (evo ``-as``), SE(3) (``-a``) or none.

Umeyama (PAMI 1991) as evo applies it: the least-squares similarity ``y ~ s R x + t`` from source
points x (estimate) to target points y (ground truth), with the sign fix that keeps R a rotation.
The aligned poses are ``[R R_i | s R t_i + t]``: translations scaled, orientations only rotated.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from mvoformer.runtime.evaluation.errors import EvaluationError


class Alignment(str, Enum):
    SIM3 = "sim3"  # rotation, translation and scale
    SE3 = "se3"  # rotation and translation
    NONE = "none"


@dataclass(frozen=True, eq=False)
class Similarity:
    """``x -> scale * rotation @ x + translation``; rotation (3, 3), translation (3,)."""

    rotation: np.ndarray
    translation: np.ndarray
    scale: float = 1.0

    @staticmethod
    def identity() -> Similarity:
        return Similarity(np.eye(3), np.zeros(3), 1.0)

    def apply_points(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) -> (N, 3)."""
        return self.scale * points @ self.rotation.T + self.translation

    def apply_poses(self, poses: np.ndarray) -> np.ndarray:
        """(N, 4, 4) -> (N, 4, 4): positions mapped, orientations rotated, still rigid poses."""
        out = np.array(poses, dtype=np.float64)
        out[:, :3, :3] = self.rotation[None] @ out[:, :3, :3]
        out[:, :3, 3] = self.apply_points(out[:, :3, 3])
        return out


def umeyama(source: np.ndarray, target: np.ndarray, with_scale: bool) -> Similarity:
    """Least-squares ``target ~ s R source + t``; source, target (N, 3)."""
    x = np.asarray(source, dtype=np.float64)
    y = np.asarray(target, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 2 or x.shape[1] != 3:
        raise EvaluationError(f"alignment needs two (N, 3) point sets, got {x.shape} and {y.shape}")
    n = x.shape[0]
    mean_x, mean_y = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mean_x, y - mean_y
    sigma_x = np.sum(xc * xc) / n  # variance of the source, Umeyama eq. 36
    cov = yc.T @ xc / n  # eq. 38
    u, d, vt = np.linalg.svd(cov)
    if np.count_nonzero(d > np.finfo(d.dtype).eps) < 2:
        raise EvaluationError(
            f"alignment is degenerate: the {n} matched positions lie on a line or a point "
            "(use --align none, or a longer trajectory)")
    sign = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2] = -1.0  # reflection -> rotation (Kabsch)
    rotation = (u * sign) @ vt
    scale = float(np.sum(d * sign) / sigma_x) if with_scale else 1.0
    translation = mean_y - scale * rotation @ mean_x
    return Similarity(rotation, translation, scale)


def align(est_positions: np.ndarray, gt_positions: np.ndarray, method: Alignment | str) -> Similarity:
    """The transform taking the estimate's (N, 3) positions onto the ground truth's."""
    method = Alignment(method)
    if method is Alignment.NONE:
        return Similarity.identity()
    return umeyama(est_positions, gt_positions, with_scale=method is Alignment.SIM3)
