"""Two-view geometry of the classical motion source: correspondences -> essential matrix -> recoverPose.

Per pair: a grid of pixels every ``grid_step`` px of frame t-1, kept where the DIS flows t-1 -> t and
t -> t-1 agree (forward-backward error below ``fb_threshold`` px); a rotation-only fit of the bearings
(robust Kabsch) tells whether there is any parallax; if there is, ``cv2.findEssentialMat`` (uniform RANSAC
sampling, prob 0.999, 1 px threshold in preprocessed pixels, preprocessed intrinsics; scored by MSAC and
polished by least squares on the inliers, or plain ``cv2.RANSAC`` with ``method=ransac``) and
``cv2.recoverPose`` give R, t with x_2 = R x_1 + t (camera-1 coordinates -> camera-2 coordinates), so frame
t's pose in frame t-1 is (R^T, -R^T t). The translation has unit length. Degenerate pairs (too few
consistent points, no parallax: static or pure rotation, RANSAC failure, too few inliers) keep the
rotation-only estimate with zero translation and say why.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import cv2
import numpy as np

from mvoformer.runtime import geometry as G
from mvoformer.runtime.errors import InputError


class EssentialMethod(str, Enum):
    # cv2.RANSAC: the tutorial call. It returns the best minimal 5-point model unrefined, so 0.1 px of flow
    # noise costs ~2 deg of translation direction on a short baseline.
    RANSAC = "ransac"
    # The same uniform RANSAC sampling, prob and threshold, scored by MSAC (truncated squared error) and
    # polished by least squares on the inliers (cv2.UsacParams): ~0.04 deg on the same noise.
    MSAC = "msac"


@dataclass(frozen=True)
class ClassicalConfig:
    grid_step: int = 6  # px between sampled correspondences (~8500 at 480x640)
    fb_threshold: float = 1.0  # px: forward-backward flow disagreement above this is an occlusion or a mismatch
    method: EssentialMethod = EssentialMethod.MSAC
    ransac_threshold: float = 1.0  # px in the preprocessed image
    ransac_prob: float = 0.999
    ransac_iters: int = 1000
    min_points: int = 50  # consistent correspondences needed to try the essential matrix
    # ... and this fraction of the grid: unrelated frames (a cut, noise) leave ~10 % consistent by chance,
    # enough for RANSAC to fit nonsense; KITTI keeps 59-68 %.
    min_consistent: float = 0.2
    min_inliers: int = 30  # points passing RANSAC and the chirality check
    # Median rotation-compensated flow below this (px) means the translation is not observable (static
    # camera, pure rotation): the essential matrix would fit noise.
    min_parallax: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "method", EssentialMethod(self.method))
        if self.grid_step < 1:
            raise InputError(f"grid step must be at least 1 px, got {self.grid_step}")
        for name in ("fb_threshold", "ransac_threshold", "min_parallax", "min_consistent"):
            if not getattr(self, name) >= 0:
                raise InputError(f"{name} must be 0 or more, got {getattr(self, name)}")


class Degenerate(str, Enum):
    FEW_POINTS = "few_points"  # too few forward-backward consistent correspondences
    NO_PARALLAX = "no_parallax"  # a rotation alone explains the flow (static or rotating camera)
    ESSENTIAL_FAILED = "essential_failed"  # findEssentialMat gave no matrix
    FEW_INLIERS = "few_inliers"  # RANSAC + chirality left too few points


@dataclass(frozen=True, eq=False)
class PairEstimate:
    """One pair's result. rotation, translation: recoverPose's (3, 3), (3,) (camera t-1 -> camera t
    coordinates, |t| = 1, or 0 when degenerate); motion: (6,) frame t in frame t-1, NED, for `PoseChain`."""

    motion: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    points: int
    inliers: int
    parallax_px: float
    degenerate: Degenerate | None = None


def relative_motion_ned(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """recoverPose's (R, t), x_2 = R x_1 + t, -> (6,) motion of camera 2 in camera 1, NED convention."""
    pose_2_in_1 = G.se3(rotation.T[None], (-rotation.T @ translation)[None])  # (1, 4, 4), camera convention
    return G.matrices_to_motions(G.camera_to_ned(pose_2_in_1))[0]


def correspondences(flow_fw: np.ndarray, flow_bw: np.ndarray, step: int,
                    fb_threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Grid pixels of frame t-1 and where the flow takes them in frame t, kept where the backward flow
    brings them back within ``fb_threshold`` px and they land inside the image.

    flow_fw, flow_bw: (H, W, 2) float32 -> p1, p2: (N, 2) float64 pixel coordinates.
    """
    h, w = flow_fw.shape[:2]
    ys, xs = np.mgrid[step // 2:h:step, step // 2:w:step]
    p1 = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(np.float32)  # (N, 2)
    p2 = p1 + flow_fw[ys.ravel(), xs.ravel()]
    maps = p2.reshape(1, -1, 2)  # (1, N, 2): remap samples the backward flow at the landing points
    back = cv2.remap(flow_bw, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0]
    inside = (p2[:, 0] >= 0) & (p2[:, 0] <= w - 1) & (p2[:, 1] >= 0) & (p2[:, 1] <= h - 1)
    keep = inside & (np.linalg.norm(p2 + back - p1, axis=1) < fb_threshold)
    return p1[keep].astype(np.float64), p2[keep].astype(np.float64)


def bearings(points: np.ndarray, k: np.ndarray) -> np.ndarray:
    """(N, 2) pixels -> (N, 3) unit rays in the camera convention."""
    rays = np.concatenate([points, np.ones((points.shape[0], 1))], axis=1) @ np.linalg.inv(k).T
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def kabsch(b1: np.ndarray, b2: np.ndarray) -> np.ndarray:
    """The rotation R minimising sum |b2 - R b1|^2 over (N, 3) pairs."""
    u, _, vt = np.linalg.svd(b2.T @ b1)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


def rotation_only(p1: np.ndarray, p2: np.ndarray, k: np.ndarray, iterations: int = 3) -> tuple[np.ndarray, float]:
    """Best pure-rotation model x_2 ~ K R K^-1 x_1 (robust Kabsch on bearings, outliers beyond 3 median
    residuals dropped) -> R (3, 3) and the median residual in pixels: the flow a rotation cannot explain."""
    if p1.shape[0] < 3:
        return np.eye(3), 0.0
    b1, b2 = bearings(p1, k), bearings(p2, k)
    keep = np.ones(p1.shape[0], dtype=bool)
    for _ in range(iterations):
        rot = kabsch(b1[keep], b2[keep])
        rotated = (b1 @ rot.T) @ k.T
        residual = np.linalg.norm(rotated[:, :2] / np.maximum(rotated[:, 2:3], 1e-9) - p2, axis=1)
        keep = residual <= max(3.0 * float(np.median(residual)), 0.5)
    return rot, float(np.median(residual))


def find_essential(p1: np.ndarray, p2: np.ndarray, k: np.ndarray,
                   config: ClassicalConfig) -> tuple[np.ndarray | None, np.ndarray | None]:
    """cv2.findEssentialMat with the configured robust estimator -> E (3, 3) or None, inlier mask (N, 1)."""
    if config.method is EssentialMethod.RANSAC:
        return cv2.findEssentialMat(p1, p2, k, method=cv2.RANSAC, prob=config.ransac_prob,
                                    threshold=config.ransac_threshold, maxIters=config.ransac_iters)
    params = cv2.UsacParams()
    params.sampler, params.score = cv2.SAMPLING_UNIFORM, cv2.SCORE_METHOD_MSAC
    params.loMethod = cv2.LOCAL_OPTIM_NULL
    params.final_polisher, params.final_polisher_iterations = cv2.LSQ_POLISHER, 10
    params.threshold, params.confidence = config.ransac_threshold, config.ransac_prob
    params.maxIterations = config.ransac_iters
    params.isParallel, params.randomGeneratorState = False, 0  # deterministic
    no_distortion = np.zeros((1, 5))
    try:
        return cv2.findEssentialMat(p1, p2, k, k, no_distortion, no_distortion, params)
    except cv2.error:  # USAC raises where RANSAC returns nothing (too few or degenerate points)
        return None, None


def estimate_pair(p1: np.ndarray, p2: np.ndarray, k: np.ndarray, config: ClassicalConfig = ClassicalConfig(),
                  candidates: int | None = None) -> PairEstimate:
    """Relative pose of one pair from correspondences p1 -> p2 (N, 2) in pixels of a camera K (3, 3);
    ``candidates``: how many grid points were tried (N of them passed the forward-backward check)."""
    rot_only, parallax = rotation_only(p1, p2, k)
    n = int(p1.shape[0])

    def fallback(reason: Degenerate, inliers: int = 0) -> PairEstimate:
        zero = np.zeros(3)
        return PairEstimate(relative_motion_ned(rot_only, zero), rot_only, zero, n, inliers, parallax, reason)

    if n < max(config.min_points, config.min_consistent * (candidates or 0)):
        return fallback(Degenerate.FEW_POINTS)
    if parallax < config.min_parallax:
        return fallback(Degenerate.NO_PARALLAX)
    e, mask = find_essential(p1, p2, k, config)
    if e is None or e.shape != (3, 3) or not np.all(np.isfinite(e)):
        # Several solutions come stacked (3k, 3); RANSAC keeps one, so anything else is a failure.
        return fallback(Degenerate.ESSENTIAL_FAILED)
    try:
        good, rot, t, mask = cv2.recoverPose(e, p1, p2, k, mask=mask)
    except cv2.error:
        return fallback(Degenerate.ESSENTIAL_FAILED)
    if good < config.min_inliers:
        return fallback(Degenerate.FEW_INLIERS, int(good))
    t = t.reshape(3) / np.linalg.norm(t)
    return PairEstimate(relative_motion_ned(rot, t), rot, t, n, int(good), parallax)
