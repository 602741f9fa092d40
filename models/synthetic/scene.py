"""Random scenes built around a camera trajectory: textured ground, walls, boxes near and far, a sky box
and independently moving boxes, with a material (texture, scale, tint) per surface.

Geometry lives in the world frame of ``camera.py`` (y down, ground plane y = 0). Everything but the
ground and the sky is an oriented box; boxes are placed where they keep a margin from every camera
position, so the camera never enters or grazes one. Moving boxes have a pose per frame.

Surfaces are numbered: 0 ground, 1 sky, ``2 + 6 k + f`` face f of box k, with f = 2 * axis + (0 for the
face on the negative side of that box axis, 1 for the positive side).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .camera import MotionKind, smooth_signal
from .textures import SURFACE_KINDS, TILE, TextureAtlas, TextureKind, make_texture

GROUND = 0
SKY = 1
# Texture (u, v) axes of the faces normal to each box axis: v runs along y (vertical) on side faces,
# so bricks and stripes stand upright. The ground is treated as a face normal to y.
TEX_AXES = ((2, 1), (0, 2), (0, 1))


@dataclass(frozen=True)
class Scene:
    """A static description of a scene over ``n_frames`` frames; arrays are read-only by convention."""

    atlas: TextureAtlas
    half: np.ndarray  # (B, 3) half extents of every box, static boxes first, then moving ones
    static_rotation: np.ndarray  # (Bs, 3, 3) box-to-world rotations
    static_position: np.ndarray  # (Bs, 3) box centres
    moving_rotation: np.ndarray  # (F, Bm, 3, 3)
    moving_position: np.ndarray  # (F, Bm, 3)
    surf_texture: np.ndarray  # (S,) texture id per surface, S = 2 + 6 B
    surf_texel: np.ndarray  # (S,) metres per texel
    surf_tint: np.ndarray  # (S, 3) colour multiplier
    surf_offset: np.ndarray  # (S, 2) texel offset of the texture on the surface
    sun: np.ndarray  # (3,) unit vector towards the sun (world, y down, so sun[1] < 0)
    ambient: float
    sky_center: np.ndarray  # (3,)
    sky_half: float
    horizon: np.ndarray  # (3,) sky colour at the horizon, RGB [0, 1] multiplier
    zenith: np.ndarray  # (3,) sky colour overhead

    @property
    def n_boxes(self) -> int:
        return self.half.shape[0]

    @property
    def n_static(self) -> int:
        return self.static_position.shape[0]

    @property
    def n_frames(self) -> int:
        return self.moving_position.shape[0]

    def box_poses(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (B, 3, 3) and centres (B, 3) of all boxes at a frame."""
        if not 0 <= frame < self.n_frames:
            raise ValueError(f"frame {frame} is outside the scene's 0..{self.n_frames - 1}")
        rot = np.concatenate([self.static_rotation, self.moving_rotation[frame]])
        pos = np.concatenate([self.static_position, self.moving_position[frame]])
        return rot, pos

    def is_moving(self, obj: np.ndarray) -> np.ndarray:
        """(N,) object ids (-2 sky, -1 ground, k box) -> (N,) bool: the object moves on its own."""
        return obj >= self.n_static


def yaw_matrix(yaw: np.ndarray) -> np.ndarray:
    """(N,) -> (N, 3, 3) rotations about +y (down), the world's vertical."""
    yaw = np.asarray(yaw, dtype=np.float64).reshape(-1)
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.zeros((yaw.shape[0], 3, 3))
    out[:, 0, 0], out[:, 0, 2], out[:, 1, 1], out[:, 2, 0], out[:, 2, 2] = c, s, 1.0, -s, c
    return out


def axis_angle_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Unit axis (3,) and (N,) angles -> (N, 3, 3) (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    a = np.asarray(angle, dtype=np.float64).reshape(-1, 1, 1)
    return np.eye(3)[None] + np.sin(a) * k[None] + (1 - np.cos(a)) * (k @ k)[None]


class _Road:
    """The camera's ground track, extended behind and ahead, parametrised by arc length."""

    def __init__(self, cams: np.ndarray, back: float, ahead: float):
        xz = cams[:, [0, 2]]
        d = np.diff(xz, axis=0)
        seg = np.linalg.norm(d, axis=1)
        first = d[0] / max(seg[0], 1e-9) if seg[0] > 1e-9 else np.array([0.0, 1.0])
        last = d[-1] / max(seg[-1], 1e-9) if seg[-1] > 1e-9 else np.array([0.0, 1.0])
        nb, na = int(np.ceil(back)), int(np.ceil(ahead))
        pre = xz[0] - first[None] * np.arange(nb, 0, -1)[:, None]
        post = xz[-1] + last[None] * np.arange(1, na + 1)[:, None]
        self.xz = np.concatenate([pre, xz, post])
        steps = np.linalg.norm(np.diff(self.xz, axis=0), axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(steps)])
        dirs = np.gradient(self.xz, axis=0)
        self.heading = np.unwrap(np.arctan2(dirs[:, 0], dirs[:, 1]))
        self.camera_s = self.s[nb:nb + cams.shape[0]]  # arc length of each camera frame

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arc lengths (N,) -> ground points (N, 3) and headings (N,)."""
        s = np.asarray(s, dtype=np.float64).reshape(-1)
        x = np.interp(s, self.s, self.xz[:, 0])
        z = np.interp(s, self.s, self.xz[:, 1])
        return np.stack([x, np.zeros_like(x), z], 1), np.interp(s, self.s, self.heading)


def right_of(heading: np.ndarray) -> np.ndarray:
    """(N,) headings -> (N, 3) unit vectors to the right of the direction of travel."""
    return np.stack([np.cos(heading), np.zeros_like(heading), -np.sin(heading)], -1)


class _Builder:
    """Collects textures, boxes and materials, rejecting boxes that come too close to the camera."""

    def __init__(self, rng: np.random.Generator, poses: np.ndarray):
        self.rng = rng
        self.cams = poses[:, :3, 3].copy()  # (F, 3) camera centres
        self.forward = poses[:, :3, 2].copy()  # (F, 3) optical axes
        self.textures: list[np.ndarray] = []
        self.static: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (R, c, half)
        self.moving: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (R (F,3,3), c (F,3), half)
        self.static_mats: list[np.ndarray] = []
        self.moving_mats: list[np.ndarray] = []

    def texture_pool(self, n: int) -> None:
        for i in range(n):
            kind = SURFACE_KINDS[i % len(SURFACE_KINDS)] if i < len(SURFACE_KINDS) else \
                SURFACE_KINDS[int(self.rng.integers(len(SURFACE_KINDS)))]
            self.textures.append(make_texture(self.rng, kind))

    def add_texture(self, kind: TextureKind) -> int:
        self.textures.append(make_texture(self.rng, kind))
        return len(self.textures) - 1

    def material(self, texel: float, texture: int | None = None, tint: float = 0.2) -> np.ndarray:
        """A material row [texture, texel, r, g, b, du, dv]."""
        tex = int(self.rng.integers(len(self.textures))) if texture is None else texture
        rgb = self.rng.uniform(1 - tint, 1 + tint, size=3)
        off = self.rng.uniform(0, TILE, size=2)
        return np.array([tex, texel, *rgb, *off])

    def box_materials(self, half: np.ndarray, texel_range: tuple[float, float]) -> np.ndarray:
        """(6, 7) materials: one texture on the sides and one on top and bottom, scale tied to the size."""
        size = float(np.max(half)) * 2
        lo, hi = texel_range
        side = self.material(size * self.rng.uniform(lo, hi) / TILE)
        top = self.material(size * self.rng.uniform(lo, hi) / TILE)
        mats = np.stack([side] * 6)
        mats[2:4] = top  # faces normal to y
        # Slightly different brightness per face pair, on top of the lighting.
        mats[:, 2:5] *= self.rng.uniform(0.9, 1.1, size=(6, 1))
        return mats

    def clearance(self, rot: np.ndarray, pos: np.ndarray, half: np.ndarray) -> np.ndarray:
        """Distance from each camera position to the box surface; rot (F,3,3) or (3,3), pos (F,3) or (3,)."""
        rel = self.cams - pos
        local = np.einsum("fji,fj->fi", rot, rel) if rot.ndim == 3 else np.einsum("fj,ji->fi", rel, rot)
        outside = np.maximum(np.abs(local) - half, 0.0)
        return np.linalg.norm(outside, axis=-1)

    def hits_static(self, points: np.ndarray, pad: float) -> bool:
        """Whether any of the points (M, 3) lies within ``pad`` metres of a static box already placed."""
        if not self.static:
            return False
        rot = np.stack([r for r, _, _ in self.static])  # (B, 3, 3)
        pos = np.stack([c for _, c, _ in self.static])  # (B, 3)
        half = np.stack([h for _, _, h in self.static])  # (B, 3)
        local = np.einsum("bji,bmj->bmi", rot, points[None] - pos[:, None])  # (B, M, 3)
        return bool((np.abs(local) <= half[:, None] + pad).all(-1).any())

    def add_static(self, pos: np.ndarray, rot: np.ndarray, half: np.ndarray, margin: float,
                   texel_range: tuple[float, float] = (0.3, 1.0), mats: np.ndarray | None = None) -> bool:
        half = np.asarray(half, dtype=np.float64)
        if self.clearance(rot, pos, half).min() < margin:
            return False
        self.static.append((rot, np.asarray(pos, dtype=np.float64), half))
        self.static_mats.append(self.box_materials(half, texel_range) if mats is None else mats)
        return True

    def add_moving(self, pos: np.ndarray, rot: np.ndarray, half: np.ndarray, margin: float,
                   texel_range: tuple[float, float] = (0.3, 1.0)) -> bool:
        half = np.asarray(half, dtype=np.float64)
        if self.clearance(rot, pos, half).min() < margin:
            return False
        self.moving.append((rot, pos, half))
        self.moving_mats.append(self.box_materials(half, texel_range))
        return True

    def add_movers(self, target: int, tries: int, attempt: Callable[[int], bool]) -> None:
        """Call ``attempt(boxes added so far)``, which tries to add one moving box and says whether it did,
        until ``target`` boxes are in or ``tries`` attempts are spent."""
        added = 0
        for _ in range(tries):
            if added >= target:
                break
            added += attempt(added)

    def ground_box(self, xz: np.ndarray, yaw: float, half: np.ndarray, margin: float, lift: float = 0.0,
                   texel_range: tuple[float, float] = (0.3, 1.0)) -> bool:
        """A box standing on the ground (or raised by ``lift`` metres) at ground point xz."""
        pos = np.array([xz[0], -half[1] - lift, xz[-1]])
        return self.add_static(pos, yaw_matrix(yaw)[0], half, margin, texel_range)

    def build(self, ground: np.ndarray, n_frames: int) -> Scene:
        rng = self.rng
        sky_tex = self.add_texture(TextureKind.SKY)
        sky = np.array([sky_tex, 8.0, 1.0, 1.0, 1.0, *rng.uniform(0, TILE, size=2)])
        b = len(self.static) + len(self.moving)
        half = np.array([h for _, _, h in self.static + self.moving]).reshape(b, 3)
        srot = np.array([r for r, _, _ in self.static]).reshape(-1, 3, 3)
        spos = np.array([c for _, c, _ in self.static]).reshape(-1, 3)
        mrot = np.stack([r for r, _, _ in self.moving], 1) if self.moving else np.zeros((n_frames, 0, 3, 3))
        mpos = np.stack([c for _, c, _ in self.moving], 1) if self.moving else np.zeros((n_frames, 0, 3))
        mats = np.concatenate([ground[None], sky[None], *self.static_mats, *self.moving_mats]).reshape(-1, 7)
        elevation = np.deg2rad(rng.uniform(20, 70))
        azimuth = rng.uniform(-np.pi, np.pi)
        sun = np.array([np.cos(elevation) * np.sin(azimuth), -np.sin(elevation), np.cos(elevation) * np.cos(azimuth)])
        centre = self.cams.mean(0)
        centre[1] = 0.0
        reach = float(np.linalg.norm(self.cams - centre, axis=1).max())
        return Scene(
            atlas=TextureAtlas(self.textures), half=half, static_rotation=srot, static_position=spos,
            moving_rotation=mrot, moving_position=mpos,
            surf_texture=mats[:, 0].astype(np.int64), surf_texel=mats[:, 1], surf_tint=mats[:, 2:5],
            surf_offset=mats[:, 5:7], sun=sun, ambient=float(rng.uniform(0.35, 0.6)),
            sky_center=centre, sky_half=max(5000.0, 2.0 * reach + 1000.0),
            horizon=np.array([0.85, 0.9, 1.0]) * rng.uniform(0.85, 1.0),
            zenith=np.array([0.35, 0.55, 0.95]) * rng.uniform(0.7, 1.0),
        )


def _boxes_beside(b: _Builder, road: _Road, count: int, s_range: tuple[float, float],
                  lateral_range: tuple[float, float], half_range: tuple[list[float], list[float]], margin: float,
                  texel_range: tuple[float, float], both_sides: bool = True) -> None:
    """``count`` static boxes beside the road: each at a random arc length in ``s_range``, a random distance
    in ``lateral_range`` to a random side (signed across the road with ``both_sides=False``), random
    half-sizes in ``half_range`` and a random yaw."""
    rng = b.rng
    for _ in range(count):
        p, h = road.at(rng.uniform(*s_range))
        side = rng.choice([-1.0, 1.0]) if both_sides else 1.0
        xz = p[0] + side * rng.uniform(*lateral_range) * right_of(h)[0]
        half = rng.uniform(*half_range)
        b.ground_box(xz[[0, 2]], rng.uniform(-np.pi, np.pi), half, margin, texel_range=texel_range)


def _driving_scene(b: _Builder, n: int) -> np.ndarray:
    rng = b.rng
    road = _Road(b.cams, back=40.0, ahead=160.0)
    margin = 2.0
    # Clutter near the road: poles, crates, parked things, a few raised signs.
    for s in np.arange(0.0, road.length, 5.0):
        if rng.random() > 0.6:
            continue
        p, h = road.at(s + rng.uniform(-2, 2))
        side = rng.choice([-1.0, 1.0])
        xz = p[0] + side * rng.uniform(5.5, 25.0) * right_of(h)[0]  # beyond the cars' lanes
        half = rng.uniform([0.2, 0.2, 0.2], [2.5, 3.0, 2.5])
        lift = rng.uniform(2.0, 4.0) if rng.random() < 0.1 else 0.0
        b.ground_box(xz[[0, 2]], h[0] + rng.uniform(-0.6, 0.6), half, margin, lift)
    # Facades along the road: the walls of the street.
    s = 0.0
    while s < road.length:
        for side in (-1.0, 1.0):
            if rng.random() < 0.5:
                continue
            length = rng.uniform(4.0, 15.0)
            p, h = road.at(s + length)
            thick, inner = rng.uniform(2.0, 6.0), rng.uniform(7.0, 16.0)
            xz = p[0] + side * (inner + thick) * right_of(h)[0]
            b.ground_box(xz[[0, 2]], h[0], np.array([thick, rng.uniform(2.0, 8.0), length]), margin,
                         texel_range=(0.1, 0.4))
        s += rng.uniform(15.0, 40.0)
    # Far skyline: big boxes tens to hundreds of metres away, for small parallax.
    _boxes_beside(b, road, int(rng.integers(10, 26)), (-100.0, road.length + 400.0), (40.0, 300.0),
                  ([5.0, 5.0, 5.0], [40.0, 40.0, 40.0]), margin, (0.05, 0.3))
    # Cars following the road, same direction or oncoming, one of them ahead at the start.
    frames = np.arange(n)

    def car(added: int) -> bool:
        oncoming = added > 0 and rng.random() < 0.4
        gap = rng.uniform(8.0, 25.0) if not oncoming else rng.uniform(30.0, 120.0)
        speed = -rng.uniform(0.4, 1.5) if oncoming else rng.uniform(0.4, 1.6)
        s_car = road.camera_s[0] + gap + speed * frames
        p, h = road.at(s_car)
        lateral = (1.0 if oncoming else rng.choice([-1.0, 1.0])) * rng.uniform(2.5, 4.0)
        half = rng.uniform([0.8, 0.6, 1.8], [1.0, 0.9, 2.4])
        pos = p + lateral * right_of(h)
        pos[:, 1] = -half[1]
        return b.add_moving(pos, yaw_matrix(h + (np.pi if oncoming else 0.0)), half, 1.0, (0.5, 1.5))

    b.add_movers(int(rng.integers(2, 5)), 40, car)
    # A box crossing the road ahead, spinning slowly.
    t0 = int(rng.integers(0, max(1, n // 2)))
    p, h = road.at(road.camera_s[t0] + rng.uniform(10.0, 30.0))
    side = rng.choice([-1.0, 1.0])
    vel = -side * rng.uniform(0.1, 0.4) * right_of(h)[0]
    start = p[0] + side * rng.uniform(4.0, 8.0) * right_of(h)[0]
    half = rng.uniform([0.4, 0.4, 0.4], [1.2, 1.2, 1.2])
    pos = start[None] + (frames - t0)[:, None] * vel[None]
    pos[:, 1] = -half[1]
    b.add_moving(pos, yaw_matrix(h[0] + np.deg2rad(rng.uniform(-3, 3)) * (frames - t0)), half, 1.0)
    ground_kind = _pick(rng, (TextureKind.NOISE, TextureKind.BLOBS, TextureKind.CHECKER))
    return b.material(rng.uniform(0.02, 0.05), b.add_texture(ground_kind), tint=0.1)


def _handheld_scene(b: _Builder, n: int) -> np.ndarray:
    rng = b.rng
    centre = b.cams.mean(0)
    room_yaw = rng.uniform(-np.pi, np.pi)
    rot = yaw_matrix(room_yaw)[0]
    ax, az = rng.uniform(2.5, 7.0, size=2)
    height = rng.uniform(1.3, 2.5)
    margin = 0.4
    # The room's walls, some left out so the far background shows through.
    for sign in (-1.0, 1.0):
        for axis, extent, other in ((0, ax, az), (2, az, ax)):
            if rng.random() < 0.25:
                continue
            offset = np.zeros(3)
            offset[axis] = sign * (extent + 0.1)
            half = np.array([0.1, height, other + 0.2]) if axis == 0 else np.array([other + 0.2, height, 0.1])
            pos = centre + rot @ offset
            pos[1] = -height
            b.add_static(pos, rot, half, margin, texel_range=(0.05, 0.25))
    # Furniture-sized boxes in the room, some raised.
    for _ in range(int(rng.integers(6, 17))):
        local = np.array([rng.uniform(-ax, ax), 0.0, rng.uniform(-az, az)])
        half = rng.uniform(0.1, 0.7, size=3)
        xz = centre + rot @ local
        lift = rng.uniform(0.0, 1.0) if rng.random() < 0.3 else 0.0
        b.ground_box(xz[[0, 2]], rng.uniform(-np.pi, np.pi), half, margin, lift, texel_range=(0.5, 2.0))
    # Outside: buildings far away.
    for _ in range(int(rng.integers(6, 13))):
        ang, dist = rng.uniform(-np.pi, np.pi), rng.uniform(15.0, 80.0)
        xz = centre + dist * np.array([np.sin(ang), 0.0, np.cos(ang)])
        half = rng.uniform([3.0, 3.0, 3.0], [15.0, 20.0, 15.0])
        b.ground_box(xz[[0, 2]], rng.uniform(-np.pi, np.pi), half, margin, texel_range=(0.1, 0.4))
    # Floating boxes wandering in front of the camera.
    frames = np.arange(n)

    def floater(added: int) -> bool:
        forward = b.forward[0]
        start = b.cams[0] + forward * rng.uniform(2.0, 5.0) + rng.uniform(-1.0, 1.0, size=3) * [1, 0.4, 1]
        wander = np.stack([rng.uniform(0.2, 0.8) * smooth_signal(rng, n, (100.0, 400.0)) for _ in range(3)], 1)
        wander *= [1.0, 0.3, 1.0]  # mostly horizontal
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        rot = axis_angle_matrix(axis, np.deg2rad(rng.uniform(0.3, 1.5)) * frames)
        half = rng.uniform(0.1, 0.35, size=3)
        pos = start[None] + wander - wander[0]
        pos[:, 1] = np.minimum(pos[:, 1], -np.linalg.norm(half))  # stay above the floor
        return b.add_moving(pos, rot, half, 0.3, (0.5, 2.0))

    b.add_movers(int(rng.integers(1, 4)), 40, floater)
    ground_kind = _pick(rng, (TextureKind.NOISE, TextureKind.CHECKER, TextureKind.BLOBS, TextureKind.BRICKS))
    return b.material(rng.uniform(0.005, 0.02), b.add_texture(ground_kind), tint=0.1)


def _aerial_scene(b: _Builder, n: int) -> np.ndarray:
    rng = b.rng
    road = _Road(b.cams, back=150.0, ahead=400.0)
    ceiling = float(-b.cams[:, 1].min()) - 12.0  # buildings stay this far below the lowest flight height
    margin = 8.0
    # About one building per 50 m x 50 m of a 320 m wide band along the flight path, leaving streets.
    _boxes_beside(b, road, int(np.clip(0.12 * road.length, 30, 300)), (0.0, road.length), (-160.0, 160.0),
                  ([4.0, 2.0, 4.0], [20.0, max(2.5, min(25.0, ceiling / 2)), 20.0]), margin, (0.1, 0.5),
                  both_sides=False)
    # Huge boxes 0.6 to 1.5 km away: a horizon with almost no parallax.
    _boxes_beside(b, road, int(rng.integers(4, 9)), (0.0, road.length), (600.0, 1500.0),
                  ([100.0, 50.0, 100.0], [400.0, 300.0, 400.0]), margin, (0.05, 0.2))
    # Vehicles on the ground in view, driving and turning.
    frames = np.arange(n)

    def vehicle(added: int) -> bool:
        t0 = 0 if added == 0 else int(rng.integers(0, max(1, n // 2)))
        spot = _view_ground_point(b, t0)
        if spot is None:
            return False
        start = spot + rng.uniform(-15.0, 15.0, size=3) * [1, 0, 1]
        heading = rng.uniform(-np.pi, np.pi) + np.deg2rad(rng.uniform(-1.0, 1.0)) * (frames - t0)
        speed = rng.uniform(0.3, 2.0)
        step = speed * np.stack([np.sin(heading), np.zeros(n), np.cos(heading)], 1)
        pos = start[None] + np.cumsum(step, 0) - np.cumsum(step, 0)[t0]
        half = rng.uniform([0.8, 0.6, 1.8], [1.0, 0.9, 2.4]) * rng.uniform(1.0, 2.0)
        pos[:, 1] = -half[1]
        # On a street: clear of buildings for 50 frames either side of the frame it was placed in view.
        window = pos[max(0, t0 - 50):t0 + 51:5]
        if b.hits_static(window, float(np.linalg.norm(half[[0, 2]]))):
            return False
        return b.add_moving(pos, yaw_matrix(heading), half, margin, (0.5, 1.5))

    b.add_movers(int(rng.integers(3, 7)), 60, vehicle)
    ground_kind = _pick(rng, (TextureKind.NOISE, TextureKind.BLOBS, TextureKind.CHECKER, TextureKind.STRIPES))
    return b.material(rng.uniform(0.1, 0.4), b.add_texture(ground_kind), tint=0.1)


def _pick(rng: np.random.Generator, options: tuple[TextureKind, ...]) -> TextureKind:
    return options[int(rng.integers(len(options)))]


def _view_ground_point(b: _Builder, frame: int) -> np.ndarray | None:
    """Where the optical axis of a frame meets the ground, or None if it points above the horizon."""
    f = b.forward[frame]
    if f[1] < 0.05:
        return None
    return b.cams[frame] + f * (-b.cams[frame, 1] / f[1])


_SCENES = {MotionKind.DRIVING: _driving_scene, MotionKind.HANDHELD: _handheld_scene,
           MotionKind.AERIAL: _aerial_scene}


def make_scene(rng: np.random.Generator, kind: MotionKind, poses: np.ndarray) -> Scene:
    """A random scene for a trajectory of the given kind. poses (F, 4, 4) camera-to-world (camera convention)."""
    b = _Builder(rng, poses)
    b.texture_pool(12)
    ground = _SCENES[MotionKind(kind)](b, poses.shape[0])
    return b.build(ground, poses.shape[0])


def custom_scene(poses: np.ndarray, static: tuple = (), moving: tuple = (), seed: int = 0,
                 ground_texel: float = 0.02) -> Scene:
    """A scene with given boxes and random textures, for analytic tests and demonstrations.

    poses (F, 4, 4) the camera trajectory (sets the frame count and the sky box); static: tuples
    (centre (3,), rotation (3, 3), half extents (3,)); moving: tuples (centres (F, 3), rotations (F, 3, 3),
    half extents (3,)). Unlike the random scenes nothing checks clearance: keep every box visible to a
    camera more than ``render.NEAR`` in front of it.
    """
    b = _Builder(np.random.default_rng(seed), poses)
    b.texture_pool(6)
    for pos, rot, half in static:
        b.add_static(np.asarray(pos, float), np.asarray(rot, float), half, margin=0.0)
    for pos, rot, half in moving:
        b.add_moving(np.asarray(pos, float), np.asarray(rot, float), half, margin=0.0)
    return b.build(b.material(ground_texel), poses.shape[0])
