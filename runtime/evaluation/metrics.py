"""Per-pose and per-pair errors as evo defines them (APE translation part, RPE), on (N, 4, 4) poses.

- APE translation: ``|p_est_i - p_gt_i|`` after alignment; rotation: angle of ``R_gt_i^T R_est_i``.
- RPE (TUM RGB-D notation): ``E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)`` for pairs (i, j), Q ground truth,
  P estimate; translation error ``|t(E)|``, rotation error the angle of ``R(E)``.
- Pairs as evo selects them from the *estimate* (its default): every ``delta`` frames, non-overlapping
  ((0, d), (d, 2d), ...), or by travelled path: starting from pose 0, an index is kept each time the
  path accumulated since the previous kept index reaches ``delta`` metres, and consecutive kept indices
  form the pairs. (evo 1.38.1's figures need pose 0 as the first start; the older code we read, 1.36,
  started at the first index reaching ``delta``.)
Inverses are rigid (R^T), as evo's ``se3_inverse``.
"""

from __future__ import annotations

import numpy as np

from mvoformer.runtime import geometry as G
from mvoformer.runtime.geometry import rigid_inverse


def rotation_angles_deg(rotations: np.ndarray) -> np.ndarray:
    """(N, 3, 3) -> (N,) rotation angles in degrees, in [0, 180]."""
    return np.degrees(np.linalg.norm(G.matrix_to_rotvec(rotations), axis=1))


def position_errors(est_poses: np.ndarray, gt_poses: np.ndarray) -> np.ndarray:
    """APE translation part: (N,) distances between matched positions."""
    return np.linalg.norm(est_poses[:, :3, 3] - gt_poses[:, :3, 3], axis=1)


def rotation_errors_deg(est_poses: np.ndarray, gt_poses: np.ndarray) -> np.ndarray:
    """Orientation error: (N,) degrees of ``R_gt^T Q R_est``, Q the constant rotation that best maps the
    estimated orientations onto the ground truth's (chordal mean: Q = polar part of sum R_gt R_est^T).

    The position alignment alone leaves the roll about a straight path's axis undetermined, so evo's
    APE rotation after it can read 100+ degrees for a good estimate; aligning the orientations themselves
    is well posed for any path. Q is the identity where the position alignment already fixed them.
    """
    r_est, r_gt = est_poses[:, :3, :3], gt_poses[:, :3, :3]
    q = orientation_alignment(r_est, r_gt)
    rel = np.transpose(r_gt, (0, 2, 1)) @ (q[None] @ r_est)
    return rotation_angles_deg(rel)


def orientation_alignment(r_est: np.ndarray, r_gt: np.ndarray) -> np.ndarray:
    """(3, 3) Q, the rotation that best maps (N, 3, 3) estimated orientations onto the ground truth's
    (chordal L2: the polar part of sum R_gt R_est^T, a proper rotation)."""
    u, _, vt = np.linalg.svd(np.einsum("nij,nkj->ik", r_gt, r_est))
    return u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt


def pairs_by_frames(n: int, delta: int) -> np.ndarray:
    """(P, 2) index pairs (0, d), (d, 2d), ... among n poses."""
    if delta < 1:
        raise ValueError(f"delta in frames must be >= 1, got {delta}")
    ids = np.arange(0, n, delta, dtype=np.int64)
    return np.stack([ids[:-1], ids[1:]], axis=1)


def pairs_by_path(positions: np.ndarray, delta: float) -> np.ndarray:
    """(P, 2) index pairs between poses about ``delta`` metres of travelled path apart (evo's rule)."""
    steps = np.concatenate([[0.0], np.linalg.norm(np.diff(positions, axis=0), axis=1)])
    ids, path = [0], 0.0
    for i, step in enumerate(steps.tolist()):  # a running sum, reset at each kept index, as evo
        path += step
        if path >= delta:
            ids.append(i)
            path = 0.0
    ids_arr = np.asarray(ids, dtype=np.int64)
    return np.stack([ids_arr[:-1], ids_arr[1:]], axis=1) if ids_arr.size > 1 else np.zeros((0, 2), np.int64)


def relative_errors(est_poses: np.ndarray, gt_poses: np.ndarray, pairs: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """RPE for (P, 2) pairs -> translation errors (P,) and rotation errors (P,) in degrees."""
    i, j = pairs[:, 0], pairs[:, 1]
    gt_rel = rigid_inverse(gt_poses[i]) @ gt_poses[j]
    est_rel = rigid_inverse(est_poses[i]) @ est_poses[j]
    e = rigid_inverse(gt_rel) @ est_rel
    return np.linalg.norm(e[:, :3, 3], axis=1), rotation_angles_deg(e[:, :3, :3])
