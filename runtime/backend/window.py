"""Sliding-window bundle adjustment over the recent keyframes, with GTSAM (Levenberg-Marquardt).

Variables: the window's keyframe poses (camera-to-world Pose3) and the landmarks at least two of them see
(Point3). Factors:
- the reprojection of every observation (GenericProjectionFactorCal3_S2), Huber-robust, its sigma scaled
  by the observation's weight (the pose network's uncertainty, where it has one);
- the network's motion between consecutive keyframes as a prior (BetweenFactorPose3): its rotation, the
  direction of its translation, and its length at the trajectory's scale, each with its own sigma (a
  covariance long along the measured direction: the network is trained on directions only);
- a prior on each landmark a keyframe that has left the window saw (``priors``: its estimate then, long
  along the ray);
- the camera's inertia: the speed of consecutive keyframe steps changes little (`speed_factor`,
  Huber-robust). Where landmarks link the steps it is outweighed; where they do not (a new map after the
  view moved on, the network-placed keyframes before the first map) it carries the scale across;
- the gauge: the oldest keyframe fixed and its distance to the next kept (that distance carries the
  trajectory's scale from earlier windows; the next keyframe's direction from it stays free, so a pose the
  window got slightly wrong when it was young is still corrected); ``held=2`` fixes both instead.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import gtsam
import numpy as np

from mvoformer.runtime.backend.keyframes import Keyframe

POINT_KEY = 1 << 32  # landmark keys follow the pose keys 0, 1, ... of the window


@dataclass(frozen=True)
class WindowConfig:
    # reprojection sigma, px at 320 px width; it weighs the tracks against the network's priors (replays of
    # 13 clips x 3 offsets, mean log ATE: 1.0 -> 0.5 -0.05 alone, -0.18 with held 1)
    sigma_px: float = 0.5
    huber: float = 1.5  # in sigmas
    prior_rot_deg: float = 1.0  # the network's rotation, per frame between the keyframes (sqrt-grown)
    prior_dir_deg: float = 10.0  # the network's translation direction, per keyframe step
    # the network's translation length at the trajectory's scale, relative: loose, since the network's lengths
    # are arbitrary and the template-refined tracks carry the scale better (replays: 0.5 -> 1.0 with 600
    # landmarks, mean log ATE -0.18 over 13 clips x 3 offsets)
    prior_len: float = 1.0
    max_points: int = 600  # landmarks per adjustment, the most seen first
    iterations: int = 5
    # keyframes held fixed: 1 holds the oldest and its distance to the next (the scale), so the second one
    # still turns and swings with the window; 2 holds both (replays: 2 -> 1 -0.05 alone, -0.18 with sigma 0.5)
    held: int = 1
    # the log speed of consecutive keyframe steps (length per frame) as a random walk, this sigma per sqrt
    # frame, Huber-robust at `huber`; 0: none. Per frame, not per second: image folders often number their
    # frames instead of timing them. Record backend_sensitivity_speed_2026-12-22.json (10 clips x 10 starts):
    # none against 0.03 +0.102 mean log ATE (9 of 10 clips higher; KITTI 01 0.126 -> 0.265 m); replays:
    # 0.05 / 0.02 against none -0.022 / -0.104 (0.02 with a blow-up); the network's own length ratio as the
    # expected change instead of none: worse (its relative lengths are noisier than the camera's inertia)
    speed_sigma: float = 0.03


def held_keyframes(config: WindowConfig, window: int) -> int:
    """How many of a ``window``-keyframe window's oldest keyframes are held: ``config.held``, but never all
    of them, and never none (a one-keyframe window still has its gauge)."""
    return max(1, min(config.held, window - 1))


def _pose3(m: np.ndarray) -> gtsam.Pose3:
    return gtsam.Pose3(gtsam.Rot3(m[:3, :3]), m[:3, 3])


def network_prior_covariance(direction: np.ndarray, length: float, frames: int, config: WindowConfig) -> np.ndarray:
    """(6, 6) covariance of a Pose3 between-factor in GTSAM's tangent order [rotation, translation]; the
    translation block is tight across ``direction`` (in the measured pose's frame, where GTSAM expresses the
    error) and loose along it."""
    d = direction / max(float(np.linalg.norm(direction)), 1e-12)
    across = (length * np.tan(np.radians(config.prior_dir_deg))) ** 2
    along = (config.prior_len * length) ** 2
    cov = np.zeros((6, 6))
    cov[:3, :3] = np.eye(3) * (np.radians(config.prior_rot_deg) ** 2 * max(frames, 1))
    cov[3:, 3:] = across * (np.eye(3) - np.outer(d, d)) + along * np.outer(d, d)
    return cov


def _speed_error(frames: tuple[int, int]) -> Callable[[gtsam.CustomFactor, gtsam.Values, list | None], np.ndarray]:
    """The error function of `speed_factor`: log(|t_c - t_b| / n_bc) - log(|t_b - t_a| / n_ab) over the
    poses a, b, c, with its Jacobians in GTSAM's Pose3 tangent [rotation, translation] (a translation
    increment v moves the position by R v; the rotation leaves it)."""
    frames_log = float(np.log(frames[1] / frames[0]))  # once: LM calls the error about 9 times per adjustment

    def error(factor, values, jacobians):
        a, b, c = (values.atPose3(key) for key in factor.keys())
        d1, d2 = b.translation() - a.translation(), c.translation() - b.translation()  # (3,) each
        q1, q2 = max(float(d1 @ d1), 1e-18), max(float(d2 @ d2), 1e-18)
        if jacobians is not None:
            for i, (pose, g) in enumerate(((a, d1 / q1), (b, -d2 / q2 - d1 / q1), (c, d2 / q2))):
                jacobians[i] = np.concatenate([np.zeros(3), g @ pose.rotation().matrix()])[None]  # (1, 6)
        return np.array([0.5 * np.log(q2 / q1) - frames_log])

    return error


def speed_factor(keys: tuple[int, int, int], frames: tuple[int, int], sigma: float, huber: float) -> gtsam.CustomFactor:
    """Three consecutive keyframes' poses: their two steps' speeds (length per frame; ``frames``, the frames
    each step spans) agree to ``sigma`` per sqrt frame between the steps' middles, Huber-robust. Written
    here because GTSAM has no factor on a ratio of distances (a CustomFactor, its analytic Jacobians)."""
    noise = gtsam.noiseModel.Isotropic.Sigma(1, sigma * np.sqrt(0.5 * (frames[0] + frames[1])))
    robust = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(huber), noise)
    return gtsam.CustomFactor(robust, list(keys), _speed_error(frames))


def _landmarks(keyframes: list[Keyframe], points: dict[int, np.ndarray], max_points: int) -> np.ndarray:
    """Ids of the landmarks two or more window keyframes see, the most seen first, at most max_points."""
    ids = np.concatenate([kf.ids for kf in keyframes])
    known = np.fromiter((int(i) in points for i in ids), bool, ids.size)
    unique, counts = np.unique(ids[known], return_counts=True)
    order = np.argsort(-counts, kind="stable")
    return np.sort(unique[order][counts[order] >= 2][:max_points])


def adjust(keyframes: list[Keyframe], points: dict[int, np.ndarray], k: np.ndarray, px: float, scale: float,
           config: WindowConfig = WindowConfig(), priors: dict | None = None, speed_frames: int | None = None) -> dict:
    """Optimise the window in place: the keyframes' poses and the landmarks they share. ``px``: pixels per
    pixel at 320 px width; ``scale``: trajectory units per network unit; ``priors``: landmark id -> (position
    (3,), covariance (3, 3)) for the landmarks that have one; ``speed_frames``: no speed factor across a
    step longer than this (None: no limit). Returns what it did."""
    cal = gtsam.Cal3_S2(k[0, 0], k[1, 1], 0.0, k[0, 2], k[1, 2])
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    huber = gtsam.noiseModel.mEstimator.Huber.Create(config.huber)
    noises: dict[float, object] = {}
    used = _landmarks(keyframes, points, config.max_points)
    for i in used:
        values.insert(POINT_KEY + int(i), points[int(i)])
    observations = 0
    for a, kf in enumerate(keyframes):
        values.insert(a, _pose3(kf.pose))
        seen = np.isin(kf.ids, used)
        sigmas = np.round(config.sigma_px * px / np.sqrt(np.maximum(kf.weight[seen], 1e-3)), 2)
        for i, uv, sigma in zip(kf.ids[seen], kf.xy[seen], sigmas):
            noise = noises.get(sigma)
            if noise is None:
                noise = noises[sigma] = gtsam.noiseModel.Robust.Create(huber, gtsam.noiseModel.Isotropic.Sigma(2, sigma))
            graph.add(gtsam.GenericProjectionFactorCal3_S2(uv, noise, a, POINT_KEY + int(i), cal))
        observations += int(seen.sum())
    for i in (int(i) for i in used if priors and int(i) in priors):
        where, cov = priors[i]
        graph.add(gtsam.PriorFactorPoint3(POINT_KEY + i, where, gtsam.noiseModel.Gaussian.Covariance(cov)))
    held = held_keyframes(config, len(keyframes))
    for a in range(held):
        graph.add(gtsam.PriorFactorPose3(a, _pose3(keyframes[a].pose), gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)))
    if held == 1 and len(keyframes) >= 2:  # the gauge's scale: the first two keyframes' distance
        d01 = float(np.linalg.norm(keyframes[1].pose[:3, 3] - keyframes[0].pose[:3, 3]))
        graph.add(gtsam.RangeFactorPose3(0, 1, d01, gtsam.noiseModel.Isotropic.Sigma(1, max(1e-4 * d01, 1e-9))))
    for a in range(1, len(keyframes)):
        kf = keyframes[a]
        measured = kf.network.copy()
        measured[:3, 3] *= scale
        length = float(np.linalg.norm(measured[:3, 3]))
        if length < 1e-9:
            continue
        direction = measured[:3, :3].T @ measured[:3, 3]  # in the measured pose's frame
        cov = network_prior_covariance(direction, length, kf.network_frames, config)
        graph.add(gtsam.BetweenFactorPose3(a - 1, a, _pose3(measured), gtsam.noiseModel.Gaussian.Covariance(cov)))
    for a in range(1, len(keyframes) - 1) if config.speed_sigma > 0 else ():
        frames = (max(keyframes[a].network_frames, 1), max(keyframes[a + 1].network_frames, 1))
        steps = [float(np.linalg.norm(keyframes[b + 1].pose[:3, 3] - keyframes[b].pose[:3, 3])) for b in (a - 1, a)]
        # a step of no length has no speed to keep; one longer than speed_frames went through a standstill
        if min(steps) > 1e-9 and (speed_frames is None or max(frames) <= speed_frames):
            graph.add(speed_factor((a - 1, a, a + 1), frames, config.speed_sigma, config.huber))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(config.iterations)
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
    result = optimizer.optimize()
    for a, kf in enumerate(keyframes[held:], held):  # the held ones keep their poses exactly
        kf.pose = result.atPose3(a).matrix()
    for i in used:
        points[int(i)] = result.atPoint3(POINT_KEY + int(i))
    return {"observations": observations, "points": int(used.size), "iterations": optimizer.iterations()}
