"""A textured corridor rendered by ray casting: frames with exact two-view geometry for the classical baseline.

Camera convention (x right, y down, z forward); the world is camera 1. Pixel centres at integers (OpenCV's
convention), so the intrinsics ``K_RENDER`` are what OpenCV's two-view routines expect.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mvoformer.runtime import geometry as G
from mvoformer.runtime.trajectory import Trajectory

# A corridor in camera-1 coordinates (x right, y down, z forward): (normal n, offset d) with n.X = d for
# walls at x = +-2, floor y = 1.5, ceiling y = -1.5 and an end wall z = 8, each with two texture axes.
PLANES = [((1, 0, 0), -2.0, (2, 1)), ((1, 0, 0), 2.0, (2, 1)), ((0, 1, 0), 1.5, (0, 2)),
          ((0, 1, 0), -1.5, (0, 2)), ((0, 0, 1), 8.0, (0, 1))]
TEXELS_PER_M = 40.0
SIZE = (260, 400)  # rendered (height, width): resized by 240/260 and centre-cropped to INPUT
INPUT = (240, 320)
K_RENDER = (300.0, 300.0, 199.5, 129.5)


def noise_texture(rng: np.random.Generator, size: int = 1024) -> np.ndarray:
    """Multi-octave value noise in [0, 255]: texture at every scale, so the flow has gradients everywhere."""
    tex = np.zeros((size, size), np.float32)
    for cells in (8, 16, 32, 64, 128, 256):
        octave = cv2.resize(rng.uniform(-1, 1, (cells, cells)).astype(np.float32), (size, size),
                            interpolation=cv2.INTER_CUBIC)
        tex += octave * (cells ** -0.3)
    return cv2.normalize(tex, None, 0, 255, cv2.NORM_MINMAX)


def corridor_textures(seed: int = 7) -> list[np.ndarray]:
    """One noise texture per plane of the corridor."""
    rng = np.random.default_rng(seed)
    return [noise_texture(rng) for _ in PLANES]


def render(textures: list[np.ndarray], pose: np.ndarray) -> np.ndarray:
    """Ray-cast the corridor from a camera with ``pose`` (4, 4) camera-to-world (world = camera 1)
    -> (H, W, 3) BGR uint8."""
    fx, fy, cx, cy = K_RENDER
    h, w = SIZE
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1) @ pose[:3, :3].T  # (H, W, 3) world
    origin = pose[:3, 3]
    best_t = np.full((h, w), np.inf)
    image = np.zeros((h, w), np.float32)
    for (normal, offset, axes), tex in zip(PLANES, textures):
        n = np.asarray(normal, dtype=np.float64)
        denom = rays @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (offset - origin @ n) / denom
        hit = (t > 1e-6) & (t < best_t)
        points = origin + t[..., None] * rays  # (H, W, 3)
        a, b = (points[..., i] * TEXELS_PER_M + tex.shape[0] / 2 for i in axes)
        sample = cv2.remap(tex, a.astype(np.float32), b.astype(np.float32), cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REFLECT)
        image = np.where(hit, sample, image)
        best_t = np.where(hit, t, best_t)
    grey = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)


def pose_of(rotvec_cam, centre) -> np.ndarray:
    """(4, 4) camera-to-world of camera 2 in camera 1's frame (camera convention)."""
    return G.se3(G.rotvec_to_matrix(np.asarray(rotvec_cam, float)[None]), np.asarray(centre, float)[None])[0]


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def rotation_error_deg(r_est: np.ndarray, r_true: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(G.matrix_to_rotvec((r_true.T @ r_est)[None])[0])))


def make_clip(textures, folder: Path, n: int = 4) -> Trajectory:
    """n frames of a forward drive with a slow yaw, written as 000000.png ...; returns the GT."""
    folder.mkdir()
    poses = [pose_of([0.0, 0.01 * i, 0.0], [0.03 * i * i, 0.0, 0.3 * i]) for i in range(n)]  # a curve: Sim(3) needs one
    for i, pose in enumerate(poses):
        cv2.imwrite(str(folder / f"{i:06d}.png"), render(textures, pose))
    return Trajectory(np.stack(poses), np.arange(n) / 10.0, "camera")
