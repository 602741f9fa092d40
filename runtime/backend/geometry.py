"""Multi-view geometry of the back end on pixel tracks (OpenCV pixel convention: pixel centres at integers;
camera x right, y down, z forward). Poses are (4, 4) camera-to-world.

OpenCV does the robust two-view fits and the triangulation; what is written here is the glue between them
(vectorised projections, depths, parallax) that none of them offers on arrays of tracks.
"""

from __future__ import annotations

import cv2
import numpy as np

from mvoformer.runtime import geometry as G
from mvoformer.runtime.motion.two_view import ClassicalConfig, bearings, find_essential, rotation_only


def world_to_camera(pose: np.ndarray) -> np.ndarray:
    """(4, 4) camera-to-world -> (4, 4) world-to-camera."""
    return G.rigid_inverse(pose[None])[0]


def project(points_cam: np.ndarray, k: np.ndarray) -> np.ndarray:
    """(N, 3) points in camera coordinates -> (N, 2) pixels (z kept away from 0)."""
    p = points_cam @ k.T
    return p[:, :2] / np.maximum(p[:, 2:3], 1e-9)


def depths(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N,) z of world points (N, 3) in the camera of a camera-to-world pose."""
    cw = world_to_camera(pose)
    return points @ cw[2, :3] + cw[2, 3]


def reprojection_px(pose: np.ndarray, points: np.ndarray, xy: np.ndarray, k: np.ndarray) -> np.ndarray:
    """(N,) pixel distance between world points (N, 3) projected into a camera and their tracks (N, 2)."""
    return _reprojection_cw(world_to_camera(pose), points, xy, k)


def _reprojection_cw(cw: np.ndarray, points: np.ndarray, xy: np.ndarray, k: np.ndarray) -> np.ndarray:
    """`reprojection_px` from the (4, 4) world-to-camera transform."""
    return np.linalg.norm(project(points @ cw[:3, :3].T + cw[:3, 3], k) - xy, axis=1)


def parallax_px(xy_a: np.ndarray, xy_b: np.ndarray, k: np.ndarray, rot: np.ndarray | None = None) -> np.ndarray:
    """(N,) what a rotation fitted on the tracks themselves (``rot``, b = R a, where already fitted) leaves of
    their motion a -> b: the parallax the translation adds (a wrong pose estimate cannot fake it)."""
    if xy_a.shape[0] < 3:
        return np.zeros(xy_a.shape[0])
    if rot is None:
        rot, _ = rotation_only(xy_a, xy_b, k)
    return np.linalg.norm(project(bearings(xy_a, k) @ rot.T, k) - xy_b, axis=1)


def relative_pose(xy_a: np.ndarray, xy_b: np.ndarray, k: np.ndarray, threshold_px: float
                  ) -> tuple[np.ndarray, np.ndarray] | None:
    """Essential matrix (MSAC + least-squares polish) and recoverPose on tracks a -> b: (pose of b in a
    (4, 4) with a unit baseline, epipolar inlier mask (N,)), or None where no model is found."""
    config = ClassicalConfig(ransac_threshold=threshold_px)
    e, mask = find_essential(xy_a, xy_b, k, config)
    if e is None or e.shape != (3, 3) or mask is None or not np.all(np.isfinite(e)):
        return None
    inliers = mask.reshape(-1).astype(bool)
    try:
        # recoverPose's own mask also drops points beyond its distance threshold (most of a driving
        # scene), so the epipolar mask stays the inlier mask; recoverPose only picks R, t.
        _, rot, t, _ = cv2.recoverPose(e, xy_a, xy_b, k, mask=mask.copy())
    except cv2.error:
        return None
    pose = np.eye(4)
    pose[:3, :3] = rot.T
    pose[:3, 3] = -rot.T @ t.reshape(3) / max(float(np.linalg.norm(t)), 1e-12)
    return pose, inliers


def triangulate(pose_a: np.ndarray, pose_b: np.ndarray, xy_a: np.ndarray, xy_b: np.ndarray,
                k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """DLT triangulation (OpenCV) of tracks seen from two camera-to-world poses -> world points (N, 3) and
    the (N,) angle between the two rays in degrees (how well the depth is determined)."""
    pa = k @ world_to_camera(pose_a)[:3]
    pb = k @ world_to_camera(pose_b)[:3]
    h = cv2.triangulatePoints(pa, pb, xy_a.T.astype(np.float64), xy_b.T.astype(np.float64))  # (4, N)
    w = np.where(np.abs(h[3]) < 1e-12, 1e-12, h[3])
    points = (h[:3] / w).T
    ra, rb = points - pose_a[:3, 3], points - pose_b[:3, 3]
    cos = np.sum(ra * rb, axis=1) / np.maximum(np.linalg.norm(ra, axis=1) * np.linalg.norm(rb, axis=1), 1e-12)
    return points, np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def solve_pnp(points: np.ndarray, xy: np.ndarray, k: np.ndarray, predicted: np.ndarray, limit_px: float,
              min_points: int) -> tuple[np.ndarray | None, np.ndarray]:
    """The camera-to-world pose that best projects world points (N, 3) onto their tracks (N, 2): OpenCV's
    iterative PnP from ``predicted`` (EPnP + RANSAC first when the prediction is far off, and then from its
    inliers only), points beyond ``limit_px`` dropped and the pose solved again. Returns (pose or None, (N,)
    outlier mask)."""
    none = np.zeros(points.shape[0], bool)
    cw = world_to_camera(predicted)
    rvec, _ = cv2.Rodrigues(cw[:3, :3])
    tvec = cw[:3, 3].copy().reshape(3, 1)
    keep = np.ones(points.shape[0], bool)
    if np.median(_reprojection_cw(cw, points, xy, k)) > limit_px:
        ok, rvec, tvec, inl = cv2.solvePnPRansac(points, xy, k, None, reprojectionError=limit_px,
                                                  iterationsCount=100, flags=cv2.SOLVEPNP_EPNP)
        if not ok or inl is None or len(inl) < min_points:
            return None, none
        # RANSAC's outliers would pull the first least-squares solve off its minimum, where too few points
        # reproject within the limit: the map was lost where RANSAC had the pose (KITTI 01, replays).
        # (Starting from the prediction's inliers too, where no RANSAC is needed, kept maps longer on poorer
        # landmarks: KITTI 01 worse, replays.)
        keep[:] = False
        keep[inl.ravel()] = True
    for _ in range(3):
        ok, rvec, tvec = cv2.solvePnP(points[keep], xy[keep], k, None, rvec, tvec, useExtrinsicGuess=True,
                                      flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            return None, none
        cam = np.eye(4)  # world-to-camera, as PnP solves it: the reprojections need no inversion
        cam[:3, :3], cam[:3, 3] = cv2.Rodrigues(rvec)[0], tvec.reshape(3)
        keep = _reprojection_cw(cam, points, xy, k) <= limit_px
        if keep.sum() < min_points:
            return None, none
    return world_to_camera(cam), ~keep
