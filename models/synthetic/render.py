"""Vectorised ray casting of a ``Scene``: nearest hit of many rays, surface geometry, and shading.

``cast`` intersects rays with the ground plane (y = 0) and every box (slab test in the box frame),
keeping the nearest hit; rays that hit nothing leave through the inside of the sky box. Boxes are
culled per camera: each box, clipped at a near plane, is projected and only rays whose pixel falls in
its bounding rectangle are tested, so the cost stays near one test per pixel and visible box.

``trace`` casts the rays through a camera's pixel centres and returns the per-pixel geometry
(z-depth, object, face, world point, point in the object's own frame); ``shade`` turns that into an
RGB image by trilinear texture lookup and Lambertian lighting; ``render`` does both, optionally with
s x s supersampling for anti-aliased edges (the geometry, and so depth and flow, always belong to the
centres of the output pixels).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .camera import PinholeCamera, rotate
from .scene import GROUND, SKY, TEX_AXES, Scene
from .textures import TILE

NO_HIT = -2  # object id of rays that hit nothing (sky)
GROUND_ID = -1  # object id of the ground plane
_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)  # (8, 3)
# The 12 edges of a box: corner pairs differing in exactly one coordinate.
_EDGES = np.array([(i, j) for i in range(8) for j in range(i + 1, 8)
                   if np.sum(_CORNERS[i] != _CORNERS[j]) == 1])  # (12, 2)
NEAR = 0.02  # metres: clip plane for culling (scenes keep cameras >= 0.3 m from every box)


@dataclass(frozen=True)
class Hits:
    t: np.ndarray  # (N,) ray parameter of the nearest hit, inf where none
    obj: np.ndarray  # (N,) int64: NO_HIT, GROUND_ID or box index
    face: np.ndarray  # (N,) int64: box face 2 * axis + side, or sky face; 0 for ground / no hit


@dataclass(frozen=True)
class Surface:
    """Per-pixel geometry of one view. depth is z-depth in the camera (the ray parameter of z = 1 rays)."""

    depth: np.ndarray  # (H, W)
    obj: np.ndarray  # (H, W) int64
    face: np.ndarray  # (H, W) int64
    point: np.ndarray  # (H, W, 3) world point
    local: np.ndarray  # (H, W, 3) point in the object's frame (box frame; world for ground; sky-centred)


def _box_windows(scene: Scene, frame: int, pose: np.ndarray, camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
    """Which boxes can be seen from a camera and the pixel rectangle each can cover.

    The box is clipped at the plane z = NEAR in front of the camera before projecting, so a box reaching
    behind the camera gets the rectangle of its visible part. NEAR is far below the clearance scenes keep
    between cameras and boxes, so no visible point is clipped away.
    Returns keep (B,) bool and windows (B, 4) int [u0, u1, v0, v1], inclusive.
    """
    rot, pos = scene.box_poses(frame)
    corners = np.einsum("bij,bkj->bki", rot, _CORNERS[None] * scene.half[:, None]) + pos[:, None]  # (B, 8, 3)
    cam = np.einsum("bkj,ji->bki", corners - pose[:3, 3], pose[:3, :3])  # (B, 8, 3) camera frame
    a, b = cam[:, _EDGES[:, 0]], cam[:, _EDGES[:, 1]]  # (B, 12, 3) edge end points
    za, zb = a[..., 2:] - NEAR, b[..., 2:] - NEAR
    crosses = (za * zb < 0)[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        cut = a + (za / (za - zb)) * (b - a)  # (B, 12, 3) where edges cross z = NEAR
    pts = np.concatenate([cam, cut], 1)  # (B, 20, 3)
    use = np.concatenate([cam[..., 2] >= NEAR, crosses], 1)  # (B, 20)
    z = np.where(use, np.maximum(pts[..., 2], NEAR), 1.0)
    k = camera.intrinsics
    u = np.where(use, k.fx * pts[..., 0] / z + k.cx - 0.5, np.nan)
    v = np.where(use, k.fy * pts[..., 1] / z + k.cy - 0.5, np.nan)
    keep = use.any(1)
    w, h = camera.width, camera.height
    with np.errstate(invalid="ignore"):
        u0, u1 = np.nanmin(np.where(keep[:, None], u, 0.0), 1), np.nanmax(np.where(keep[:, None], u, 0.0), 1)
        v0, v1 = np.nanmin(np.where(keep[:, None], v, 0.0), 1), np.nanmax(np.where(keep[:, None], v, 0.0), 1)
    win = np.stack([np.floor(u0) - 1, np.ceil(u1) + 1, np.floor(v0) - 1, np.ceil(v1) + 1], 1)
    keep &= (win[:, 1] >= 0) & (win[:, 0] <= w - 1) & (win[:, 3] >= 0) & (win[:, 2] <= h - 1)
    win = np.clip(win, 0, [w - 1, w - 1, h - 1, h - 1]).astype(np.int64)
    return keep, win


def _slab(o: np.ndarray, d: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ray-box slab test in the box frame. o (3,), d (3, n) ray directions by component, half (3,)
    -> hit (n,) bool, t_near (n,), face (n,) (valid where hit).

    One axis at a time on 1-D arrays: numpy reduces over a trailing axis of length 3 slowly.
    """
    near, far = [], []
    with np.errstate(divide="ignore", invalid="ignore"):
        for a in range(3):
            inv = 1.0 / d[a]
            t1 = (-half[a] - o[a]) * inv
            t2 = (half[a] - o[a]) * inv
            near.append(np.minimum(t1, t2))
            far.append(np.maximum(t1, t2))
    t_near = np.maximum(np.maximum(near[0], near[1]), near[2])
    t_far = np.minimum(np.minimum(far[0], far[1]), far[2])
    hit = (t_near <= t_far) & (t_near > 1e-9)
    face = np.zeros(t_near.shape[0], dtype=np.int64)
    idx = np.nonzero(hit)[0]
    axis = np.where(near[0][idx] == t_near[idx], 0, np.where(near[1][idx] == t_near[idx], 1, 2))
    # A ray travelling towards -axis enters through the face on the positive side.
    face[idx] = 2 * axis + (d[axis, idx] < 0)
    return hit, t_near, face


def cast(scene: Scene, frame: int, origin: np.ndarray, dirs: np.ndarray, pix: np.ndarray, camera: PinholeCamera,
         pose: np.ndarray, grid: bool = False, sky: bool = True) -> Hits:
    """Nearest hit of rays ``origin + t * dirs`` (t > 0) with the scene as it is at ``frame``.

    origin (3,) world; dirs (N, 3) world; pix (N, 2) the pixel (u, v) of each ray in the camera
    ``pose`` (camera-to-world, centre = origin) seen by ``camera``, used to cull boxes; with
    grid=True the rays are that camera's full pixel grid in row-major order and pix is ignored.
    With sky=False rays that hit nothing keep t = inf and obj = NO_HIT.
    """
    n = dirs.shape[0]
    best_t = np.full(n, np.inf)
    best_obj = np.full(n, NO_HIT, dtype=np.int64)
    best_face = np.zeros(n, dtype=np.int64)
    if origin[1] < 0:  # above the ground plane y = 0
        with np.errstate(divide="ignore", invalid="ignore"):
            tg = -origin[1] / dirs[:, 1]
        down = (dirs[:, 1] > 0) & np.isfinite(tg)
        best_t[down] = tg[down]
        best_obj[down] = GROUND_ID
    keep, win = _box_windows(scene, frame, pose, camera)
    rot, pos = scene.box_poses(frame)
    dirs_t = np.ascontiguousarray(dirs.T)  # (3, N): per-component gathers and arithmetic stay 1-D
    if grid:
        index = np.arange(n).reshape(camera.height, camera.width)
    else:
        order = np.argsort(pix[:, 1], kind="stable")
        rows_sorted = pix[order, 1]
    for k in np.nonzero(keep)[0]:
        u0, u1, v0, v1 = win[k]
        if grid:
            idx = index[v0:v1 + 1, u0:u1 + 1].ravel()
        else:
            lo = np.searchsorted(rows_sorted, v0 - 1.0, "left")
            hi = np.searchsorted(rows_sorted, v1 + 1.0, "right")
            sub = order[lo:hi]
            pu = pix[sub, 0]
            idx = sub[(pu >= u0 - 1.0) & (pu <= u1 + 1.0)]
        if idx.size == 0:
            continue
        r = rot[k]
        sub = dirs_t[:, idx]  # (3, n)
        local = r[0][:, None] * sub[0] + r[1][:, None] * sub[1] + r[2][:, None] * sub[2]  # R^T d, (3, n)
        hit, t, face = _slab(r.T @ (origin - pos[k]), local, scene.half[k])
        better = hit & (t < best_t[idx])
        sel = idx[better]
        best_t[sel] = t[better]
        best_obj[sel] = k
        best_face[sel] = face[better]
    if sky:
        miss = np.nonzero(best_obj == NO_HIT)[0]
        if miss.size:
            d = dirs[miss]
            o = origin - scene.sky_center
            with np.errstate(divide="ignore", invalid="ignore"):
                t_exit = np.maximum((-scene.sky_half - o) / d, (scene.sky_half - o) / d)  # (m, 3)
            axis = t_exit.argmin(1)
            rows = np.arange(miss.size)
            best_t[miss] = t_exit[rows, axis]
            best_face[miss] = 2 * axis + (d[rows, axis] > 0)
    return Hits(best_t, best_obj, best_face)


def trace(scene: Scene, camera: PinholeCamera, pose: np.ndarray, frame: int) -> Surface:
    """Geometry at the pixel centres of camera ``pose`` (camera-to-world) at ``frame``."""
    h, w = camera.height, camera.width
    dirs = rotate(camera.ray_grid().reshape(-1, 3), pose[:3, :3])  # (H*W, 3) world, z = 1 in the camera
    origin = pose[:3, 3]
    hits = cast(scene, frame, origin, dirs, np.empty((0, 2)), camera, pose, grid=True)
    point = origin + hits.t[:, None] * dirs
    local = point.copy()
    boxes = np.nonzero(hits.obj >= 0)[0]
    rot, pos = scene.box_poses(frame)
    k = hits.obj[boxes]
    local[boxes] = np.einsum("nji,nj->ni", rot[k], point[boxes] - pos[k])  # R^T (X - c)
    sky = hits.obj == NO_HIT
    local[sky] = point[sky] - scene.sky_center
    return Surface(hits.t.reshape(h, w), hits.obj.reshape(h, w), hits.face.reshape(h, w),
                   point.reshape(h, w, 3), local.reshape(h, w, 3))


def surface_ids(scene: Scene, obj: np.ndarray, face: np.ndarray) -> np.ndarray:
    """Material index per hit: GROUND, SKY or 2 + 6 k + face."""
    return np.where(obj >= 0, 2 + 6 * obj + face, np.where(obj == GROUND_ID, GROUND, SKY))


def normals(scene: Scene, frame: int, obj: np.ndarray, face: np.ndarray) -> np.ndarray:
    """(N,) hits -> (N, 3) outward world normals; the ground's is up (-y); sky gets zeros."""
    rot, _ = scene.box_poses(frame)
    # Table of the 6 face normals of every box (B, 6, 3), then one gather; row B is the ground, B + 1 the sky.
    table = np.zeros((scene.n_boxes + 2, 6, 3))
    table[:-2, 0::2] = -rot.transpose(0, 2, 1)
    table[:-2, 1::2] = rot.transpose(0, 2, 1)
    table[-2, :, 1] = -1.0
    row = np.where(obj >= 0, obj, np.where(obj == GROUND_ID, scene.n_boxes, scene.n_boxes + 1))
    return table[row, face]


def shade(scene: Scene, surf: Surface, camera: PinholeCamera, pose: np.ndarray, frame: int) -> np.ndarray:
    """(H, W, 3) uint8 RGB image of a traced view."""
    h, w = surf.depth.shape
    obj, face = surf.obj.ravel(), surf.face.ravel()
    local = surf.local.reshape(-1, 3)
    sid = surface_ids(scene, obj, face)
    axis = np.where(obj == GROUND_ID, 1, face // 2)
    ua = np.array([a[0] for a in TEX_AXES])[axis]
    va = np.array([a[1] for a in TEX_AXES])[axis]
    rows = np.arange(obj.shape[0])
    texel = scene.surf_texel[sid]
    tu = local[rows, ua] / texel + scene.surf_offset[sid, 0]
    tv = local[rows, va] / texel + scene.surf_offset[sid, 1]
    # The six inside faces of the sky box share one texture; shift it per face so that it does not
    # mirror across the box's edges.
    sky_shift = np.where(obj == NO_HIT, face * 0.37 * TILE, 0.0)
    tu += sky_shift
    tv += 1.7 * sky_shift
    normal = normals(scene, frame, obj, face)
    view = surf.point.reshape(-1, 3) - pose[:3, 3]
    sky = obj == NO_HIT
    cos = np.abs(np.einsum("nj,nj->n", normal, view)) / np.sqrt(np.einsum("nj,nj->n", view, view))
    cos = np.where(sky, 1.0, np.maximum(cos, 0.05))
    # Texels per pixel: depth / f across the view, stretched by 1/cos along the slant; the square root
    # of the stretch is a compromise between blur (full stretch) and aliasing (none).
    f = 0.5 * (camera.intrinsics.fx + camera.intrinsics.fy)
    level = 0.5 * np.log2(np.maximum((surf.depth.ravel() / (f * texel)) ** 2 / cos, 1e-12))
    colour = scene.atlas.sample(scene.surf_texture[sid], tu, tv, level)
    light = scene.ambient + (1.0 - scene.ambient) * np.maximum(np.einsum("nj,j->n", normal, scene.sun), 0.0)
    light[sky] = 1.0
    colour *= (scene.surf_tint[sid] * light[:, None]).astype(np.float32)
    if sky.any():
        elevation = np.clip(-local[sky, 1] / np.linalg.norm(local[sky], axis=1), 0.0, 1.0)
        grad = scene.horizon + (scene.zenith - scene.horizon) * np.sqrt(elevation)[:, None]
        colour[sky] *= grad.astype(np.float32)
    return np.clip(np.rint(colour), 0, 255).astype(np.uint8).reshape(h, w, 3)


def render(scene: Scene, camera: PinholeCamera, pose: np.ndarray, frame: int,
           supersample: int = 1) -> tuple[np.ndarray, Surface]:
    """Image (H, W, 3) uint8 RGB and the geometry at the output pixel centres."""
    surf = trace(scene, camera, pose, frame)
    if supersample <= 1:
        return shade(scene, surf, camera, pose, frame), surf
    fine = camera.scaled(supersample)
    image = shade(scene, trace(scene, fine, pose, frame), fine, pose, frame)
    return cv2.resize(image, (camera.width, camera.height), interpolation=cv2.INTER_AREA), surf
