"""Exact forward optical flow between two views, with occlusion, and the static flow implied by depth.

The flow of pixel (u, v) of frame t is where the surface point seen there is in frame t + 1, minus
(u, v), in pixels (dx, dy). Points on moving boxes move with their box (the point's coordinates in the
box frame are fixed), every other point is static. A pixel's flow is valid when its point is in front
of camera t + 1, projects inside the image and is visible there: a ray cast from camera t + 1 towards
the point meets nothing closer (a shadow-ray test against the scene at t + 1, exact, no depth-map
tolerance). Invalid pixels keep their geometric flow where the point is in front of the camera, zero
where it is behind.
"""

from __future__ import annotations

import numpy as np

from .camera import PinholeCamera, rotate
from .render import NO_HIT, Surface, cast
from .scene import Scene

VISIBLE_TOLERANCE = 1e-6  # relative: a hit closer than (1 - tol) of the way to the point occludes it


def moved_points(scene: Scene, surf: Surface, frame: int) -> np.ndarray:
    """(H, W, 3) world positions at ``frame + 1`` of the points seen in a view traced at ``frame``."""
    point = surf.point.reshape(-1, 3).copy()
    obj = surf.obj.ravel()
    boxes = np.nonzero(obj >= 0)[0]
    rot, pos = scene.box_poses(frame + 1)
    k = obj[boxes]
    point[boxes] = np.einsum("nij,nj->ni", rot[k], surf.local.reshape(-1, 3)[boxes]) + pos[k]
    return point.reshape(surf.point.shape)


def exact_flow(scene: Scene, camera: PinholeCamera, surf: Surface, pose_next: np.ndarray,
               frame: int) -> tuple[np.ndarray, np.ndarray]:
    """Flow from a view traced at ``frame`` to camera ``pose_next`` (camera-to-world) at ``frame + 1``.

    Returns flow (H, W, 2) float32 pixels (dx, dy) and valid (H, W) bool.
    """
    h, w = surf.depth.shape
    moved = moved_points(scene, surf, frame).reshape(-1, 3)
    cam = rotate(moved - pose_next[:3, 3], pose_next[:3, :3].T)  # (N, 3) in camera t + 1
    uv, z = camera.project(cam)
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    flow = uv - np.stack([u.ravel(), v.ravel()], 1)
    front = z > 1e-6
    flow[~front] = 0.0
    inside = front & (uv[:, 0] >= -0.5) & (uv[:, 0] <= w - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= h - 0.5)
    valid = inside.copy()
    idx = np.nonzero(inside)[0]
    if idx.size:
        origin = pose_next[:3, 3]
        hits = cast(scene, frame + 1, origin, moved[idx] - origin, uv[idx], camera, pose_next, sky=False)
        # Rays aimed at the point itself (t = 1); anything met before it hides it. Sky points lie on
        # the sky box, which cast(sky=False) does not test, so only real geometry can occlude them.
        blocked = (hits.obj != NO_HIT) & (hits.t < 1.0 - VISIBLE_TOLERANCE)
        valid[idx[blocked]] = False
    return flow.reshape(h, w, 2).astype(np.float32), valid.reshape(h, w)


def flow_from_depth(depth: np.ndarray, camera: PinholeCamera, relative: np.ndarray) -> np.ndarray:
    """Flow of a static scene from its z-depth. depth (H, W); relative (4, 4) maps camera-t points to
    camera t + 1 (inv(P_{t+1}) @ P_t for camera-to-world poses P). Returns (H, W, 2) float64 pixels."""
    h, w = depth.shape
    points = camera.ray_grid() * depth[..., None]  # (H, W, 3) camera t
    moved = rotate(points.reshape(-1, 3), relative[:3, :3]) + relative[:3, 3]
    uv, _ = camera.project(moved)
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    return (uv - np.stack([u.ravel(), v.ravel()], 1)).reshape(h, w, 2)
