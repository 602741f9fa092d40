"""The TartanVO / MVOFormer evaluation scale: every estimated motion rescaled to the GT motion norm.

``Tester.py`` of MVOFormer (and TartanVO's ``vo_trajectory_from_folder.py`` with a pose file) normalise
each predicted frame-to-frame translation and multiply it by the norm of the ground-truth motion of
the same frame pair, then chain the motions and compute the ATE with scale alignment. Rotations are
kept. The norm of a relative translation does not depend on the camera/NED convention.
"""

from __future__ import annotations

import numpy as np

from mvoformer.runtime.geometry import rigid_inverse


def rescale_to_gt_motion(est_poses: np.ndarray, gt_poses: np.ndarray) -> np.ndarray:
    """(N, 4, 4) matched poses -> (N, 4, 4) estimate with ``|t(P_i^-1 P_{i+1})| = |t(Q_i^-1 Q_{i+1})|``.

    Starts at the estimate's first pose. A motion estimated as exactly zero has no direction and stays zero.
    """
    est_rel = rigid_inverse(est_poses[:-1]) @ est_poses[1:]
    gt_norm = np.linalg.norm(np.diff(gt_poses[:, :3, 3], axis=0), axis=1)  # = |t(Q_i^-1 Q_{i+1})|
    est_norm = np.linalg.norm(est_rel[:, :3, 3], axis=1)
    factor = np.divide(gt_norm, est_norm, out=np.zeros_like(est_norm), where=est_norm > 0)
    est_rel[:, :3, 3] *= factor[:, None]
    out = np.empty_like(est_poses)
    out[0] = est_poses[0]
    for k, motion in enumerate(est_rel):
        out[k + 1] = out[k] @ motion
    return out
