"""KITTI odometry t_rel / r_rel as the devkit's ``evaluate_odometry.cpp`` computes them.

For every 10th frame as a start and each length L in 100..800 m, the segment ends at the first frame
whose ground-truth travelled distance exceeds the start's by more than L (skipped if there is none).
Segment error ``E = (P_i^-1 P_j)^-1 (Q_i^-1 Q_j)``; t_err = |t(E)| / L, r_err = angle(R(E)) / L with
the angle from ``acos((trace - 1) / 2)``. The sequence figures are the means over all segments (the
devkit's ``stats.txt``): t_rel in %, r_rel in degrees per 100 m. Inverses are general matrix inverses,
as the devkit's: KITTI files hold rotations to 6-7 digits, and acos near 1 magnifies the difference
between ``R^-1`` and ``R^T`` (about 1e-6 rad/m on KITTI 00).
"""

from __future__ import annotations

import numpy as np

KITTI_LENGTHS = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
KITTI_STEP = 10


def segment_errors(est_poses: np.ndarray, gt_poses: np.ndarray, lengths=KITTI_LENGTHS,
                   step: int = KITTI_STEP) -> np.ndarray:
    """(S, 4) rows [first_frame, length, t_err (m/m), r_err (rad/m)] for all segments that fit."""
    dist = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(gt_poses[:, :3, 3], axis=0), axis=1))])
    firsts = np.arange(0, len(gt_poses), step, dtype=np.int64)
    rows = []
    for length in lengths:
        last = np.searchsorted(dist, dist[firsts] + length, side="right")  # first dist > start + L
        ok = last < len(dist)
        if not np.any(ok):
            continue
        i, j = firsts[ok], last[ok]
        gt_rel = np.linalg.inv(gt_poses[i]) @ gt_poses[j]
        est_rel = np.linalg.inv(est_poses[i]) @ est_poses[j]
        err = np.linalg.inv(est_rel) @ gt_rel
        t_err = np.linalg.norm(err[:, :3, 3], axis=1)
        cos = np.clip(0.5 * (np.trace(err[:, :3, :3], axis1=1, axis2=2) - 1.0), -1.0, 1.0)
        rows.append(np.stack([i, np.full(i.shape, length), t_err / length, np.arccos(cos) / length], axis=1))
    if not rows:
        return np.zeros((0, 4))
    out = np.concatenate(rows)
    return out[np.lexsort((out[:, 1], out[:, 0]))]  # devkit order: by start frame, then length


def kitti_metrics(est_poses: np.ndarray, gt_poses: np.ndarray, lengths=KITTI_LENGTHS,
                  step: int = KITTI_STEP) -> dict | None:
    """{t_rel_percent, r_rel_deg_per_100m, segments}, or None where the path is shorter than every length."""
    seg = segment_errors(est_poses, gt_poses, lengths, step)
    if seg.shape[0] == 0:
        return None
    return {
        "t_rel_percent": float(np.mean(seg[:, 2]) * 100.0),
        "r_rel_deg_per_100m": float(np.degrees(np.mean(seg[:, 3])) * 100.0),
        "segments": int(seg.shape[0]),
    }
