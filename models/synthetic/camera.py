"""The pinhole camera of the synthetic scenes and random camera trajectories of three kinds (driving,
hand-held, aerial).

Conventions, used throughout the synthetic package:
- Camera frame: x right, y down, z forward (OpenCV, KITTI). Poses are camera-to-world 4x4 matrices.
- World frame: the same axes at the origin, so gravity points along +y and the ground is the plane
  y = 0 with the camera above it at negative y. ``mvoformer.runtime.geometry.camera_to_ned`` (the
  official ``kitti2tartan``) then turns these poses into TartanAir NED poses whose world frame is a
  true NED frame (x north = our z, y east = our x, z down = our y).
- Pixels: pixel (u, v) (column, row index) looks along the ray ((u + 0.5 - cx) / fx, (v + 0.5 - cy) / fy, 1),
  the convention of MVOFormer's intrinsics layer and of TartanAir (cx = W/2 is the image centre).
  OpenCV routines that put pixel centres at integers want cx - 0.5, cy - 0.5.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from mvoformer.runtime.camera import Intrinsics


class MotionKind(str, Enum):
    DRIVING = "driving"  # forward on the ground, ~1 m/frame at 10 Hz, yaw turns, small pitch/roll
    HANDHELD = "handheld"  # slow 6-DoF wobble, small translations
    AERIAL = "aerial"  # high altitude, looking down-forward, 6-DoF


@dataclass(frozen=True)
class PinholeCamera:
    """A ``width`` x ``height`` pinhole camera with the runtime's `Intrinsics` (pixel-centre convention above)."""

    intrinsics: Intrinsics
    width: int
    height: int

    def scaled(self, factor: int) -> PinholeCamera:
        """The same camera sampled factor x finer (exact for the pixel-centre convention above)."""
        k = self.intrinsics
        return PinholeCamera(Intrinsics(k.fx * factor, k.fy * factor, k.cx * factor, k.cy * factor),
                             self.width * factor, self.height * factor)

    def ray_grid(self) -> np.ndarray:
        """(H, W, 3) camera-frame rays through the pixel centres, z = 1 (so ray length t is the depth)."""
        k = self.intrinsics
        u = (np.arange(self.width) + 0.5 - k.cx) / k.fx
        v = (np.arange(self.height) + 0.5 - k.cy) / k.fy
        rays = np.empty((self.height, self.width, 3))
        rays[..., 0] = u[None, :]
        rays[..., 1] = v[:, None]
        rays[..., 2] = 1.0
        return rays

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) camera-frame points -> (N, 2) pixel index coordinates (u, v) and (N,) depths z.
        Points with z <= 0 get NaN coordinates."""
        k = self.intrinsics
        z = points[:, 2]
        safe = np.where(z > 1e-9, z, np.nan)
        uv = np.stack([k.fx * points[:, 0] / safe + k.cx - 0.5,
                       k.fy * points[:, 1] / safe + k.cy - 0.5], axis=1)
        return uv, z


def rotate(points: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """(N, 3) points, (3, 3) rotation -> (N, 3) rotated points (points @ rot.T).

    einsum, not ``@``: ``@`` hands large (N, 3) x (3, 3) products to multi-threaded BLAS, which stalls
    for tens of milliseconds on a busy machine; einsum runs a single-threaded loop at a steady speed.
    """
    return np.einsum("nj,ij->ni", points, rot)


def random_camera(rng: np.random.Generator, height: int, width: int) -> PinholeCamera:
    """Horizontal field of view 35..95 degrees (35: a KITTI frame cropped to 4:3), fy within 2 % of fx,
    principal point up to 4 % off centre."""
    hfov = np.deg2rad(rng.uniform(35.0, 95.0))
    fx = width / 2.0 / np.tan(hfov / 2.0)
    fy = fx * rng.uniform(0.98, 1.02)
    cx = width / 2.0 + rng.uniform(-0.04, 0.04) * width
    cy = height / 2.0 + rng.uniform(-0.04, 0.04) * height
    return PinholeCamera(Intrinsics(float(fx), float(fy), float(cx), float(cy)), int(width), int(height))


def look_rotation(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """(N,) angles in radians -> (N, 3, 3) camera-to-world rotations R_y(yaw) R_x(pitch) R_z(roll).

    yaw > 0 turns right (about +y, down), pitch > 0 looks up, roll about the optical axis.
    """
    yaw, pitch, roll = (np.asarray(a, dtype=np.float64).reshape(-1) for a in (yaw, pitch, roll))
    n = yaw.shape[0]
    cy_, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    one, zero = np.ones(n), np.zeros(n)
    ry = np.stack([cy_, zero, sy, zero, one, zero, -sy, zero, cy_], 1).reshape(n, 3, 3)
    rx = np.stack([one, zero, zero, zero, cp, -sp, zero, sp, cp], 1).reshape(n, 3, 3)
    rz = np.stack([cr, -sr, zero, sr, cr, zero, zero, zero, one], 1).reshape(n, 3, 3)
    return ry @ rx @ rz


def smooth_signal(rng: np.random.Generator, n: int, periods: tuple[float, float], components: int = 3) -> np.ndarray:
    """(n,) smooth random signal, a sum of sinusoids with periods (in frames) drawn from ``periods``,
    scaled so that its largest possible magnitude is 1."""
    t = np.arange(n, dtype=np.float64)
    amp = rng.uniform(0.3, 1.0, size=components)
    period = rng.uniform(*periods, size=components)
    phase = rng.uniform(0, 2 * np.pi, size=components)
    sig = (amp[:, None] * np.sin(2 * np.pi * t[None] / period[:, None] + phase[:, None])).sum(0)
    return sig / amp.sum()


def _poses(position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    out = np.tile(np.eye(4), (position.shape[0], 1, 1))
    out[:, :3, :3] = rotation
    out[:, :3, 3] = position
    return out


def _driving(rng: np.random.Generator, n: int) -> np.ndarray:
    speed = rng.uniform(0.6, 1.4) * (1.0 + 0.25 * smooth_signal(rng, n, (40, 200)))  # m/frame
    # Yaw rate: long straights and turns of up to ~2.5 deg/frame.
    yaw_rate = np.deg2rad(rng.uniform(0.3, 2.5)) * smooth_signal(rng, n, (60, 300))
    heading = rng.uniform(-np.pi, np.pi) + np.cumsum(yaw_rate)
    step = np.stack([np.sin(heading), np.zeros(n), np.cos(heading)], 1) * speed[:, None]
    position = np.cumsum(np.concatenate([np.zeros((1, 3)), step[:-1]]), axis=0)
    height = rng.uniform(1.2, 1.9)
    position[:, 1] = -height + 0.02 * smooth_signal(rng, n, (5, 20))
    yaw = heading + np.deg2rad(0.5) * smooth_signal(rng, n, (10, 60))
    pitch = np.deg2rad(rng.uniform(-3, 1)) + np.deg2rad(0.8) * smooth_signal(rng, n, (8, 40))
    roll = np.deg2rad(0.8) * smooth_signal(rng, n, (8, 40))
    return _poses(position, look_rotation(yaw, pitch, roll))


def _handheld(rng: np.random.Generator, n: int) -> np.ndarray:
    heading0 = rng.uniform(-np.pi, np.pi)
    drift_dir = heading0 + rng.uniform(-1.0, 1.0)
    drift = rng.uniform(0.005, 0.04)  # m/frame
    t = np.arange(n)
    position = np.zeros((n, 3))
    position[:, 0] = np.sin(drift_dir) * drift * t
    position[:, 2] = np.cos(drift_dir) * drift * t
    for axis, amp in ((0, 0.4), (1, 0.15), (2, 0.4)):
        position[:, axis] += rng.uniform(0.3, 1.0) * amp * smooth_signal(rng, n, (40, 200))
    position[:, 1] += -rng.uniform(1.2, 1.8)
    yaw = heading0 + np.deg2rad(rng.uniform(5, 35)) * smooth_signal(rng, n, (80, 300)) \
        + np.deg2rad(2.0) * smooth_signal(rng, n, (15, 50))
    pitch = np.deg2rad(rng.uniform(-15, 5)) + np.deg2rad(4.0) * smooth_signal(rng, n, (20, 120))
    roll = np.deg2rad(3.0) * smooth_signal(rng, n, (20, 120))
    return _poses(position, look_rotation(yaw, pitch, roll))


def _aerial(rng: np.random.Generator, n: int) -> np.ndarray:
    speed = rng.uniform(0.8, 2.5) * (1.0 + 0.2 * smooth_signal(rng, n, (50, 200)))
    yaw_rate = np.deg2rad(rng.uniform(0.1, 1.2)) * smooth_signal(rng, n, (80, 300))
    heading = rng.uniform(-np.pi, np.pi) + np.cumsum(yaw_rate)
    step = np.stack([np.sin(heading), np.zeros(n), np.cos(heading)], 1) * speed[:, None]
    position = np.cumsum(np.concatenate([np.zeros((1, 3)), step[:-1]]), axis=0)
    altitude = rng.uniform(25.0, 80.0)
    position[:, 1] = -altitude - rng.uniform(2.0, 8.0) * smooth_signal(rng, n, (60, 250))
    # Side-slip and a camera that looks down-forward with its own 6-DoF wobble.
    yaw = heading + np.deg2rad(rng.uniform(0, 25)) * smooth_signal(rng, n, (80, 300))
    pitch = -np.deg2rad(rng.uniform(25, 60)) + np.deg2rad(5.0) * smooth_signal(rng, n, (30, 150))
    roll = np.deg2rad(5.0) * smooth_signal(rng, n, (30, 150))
    return _poses(position, look_rotation(yaw, pitch, roll))


_TRAJECTORIES = {MotionKind.DRIVING: _driving, MotionKind.HANDHELD: _handheld, MotionKind.AERIAL: _aerial}


def make_trajectory(rng: np.random.Generator, kind: MotionKind, n_frames: int) -> np.ndarray:
    """(n_frames, 4, 4) camera-to-world poses (camera convention, world y down) of the given kind."""
    if n_frames < 2:
        raise ValueError(f"a trajectory needs at least 2 frames, got n_frames={n_frames}")
    return _TRAJECTORIES[MotionKind(kind)](rng, n_frames)
