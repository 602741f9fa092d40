"""Procedural tileable textures and a mip-mapped texture atlas sampled with ``cv2.remap``.

Every texture is a square ``(T, T, 3)`` uint8 RGB tile that wraps seamlessly, so a surface can repeat
it without seams. Each kind carries detail at every scale (fractal noise under every pattern) so that
dense optical flow (OpenCV DIS) finds texture everywhere, and no kind has flat regions.

Texture coordinates are continuous texels of the finest level with texel ``i`` covering ``[i, i+1)``.
The atlas keeps one tile grid per mip level (each level a 2x2 box average of the one above, which
preserves tiling) with a one-texel wrapped border around every tile so that bilinear taps at a tile's
edge read the opposite edge, never a neighbouring tile. Sampling blends the two mip levels around the
requested level (trilinear filtering), which keeps far and grazing surfaces free of aliasing: aliased
texture would change from frame to frame and break brightness constancy.
"""

from __future__ import annotations

from enum import Enum

import cv2
import numpy as np

TILE = 256  # texels per tile side at the finest level; a power of two
MIN_TILE = 4  # coarsest mip level's tile side


class TextureKind(str, Enum):
    NOISE = "noise"
    CHECKER = "checker"
    STRIPES = "stripes"
    BLOBS = "blobs"
    BRICKS = "bricks"
    SKY = "sky"


SURFACE_KINDS = (TextureKind.NOISE, TextureKind.CHECKER, TextureKind.STRIPES, TextureKind.BLOBS, TextureKind.BRICKS)


def fractal_noise(rng: np.random.Generator, size: int, beta: float) -> np.ndarray:
    """Periodic noise with power spectrum ~ 1/f^beta, (size, size) float32, zero mean, unit std.

    Built in the Fourier domain, so it tiles exactly; beta ~ 1 is grainy, ~ 3 is cloud-like.
    """
    fy = np.fft.fftfreq(size)[:, None]
    fx = np.fft.rfftfreq(size)[None, :]
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    amp = f ** (-beta / 2.0)
    amp[0, 0] = 0.0
    spec = (rng.normal(size=f.shape) + 1j * rng.normal(size=f.shape)) * amp
    noise = np.fft.irfft2(spec, s=(size, size))
    noise = (noise - noise.mean()) / max(noise.std(), 1e-12)
    return noise.astype(np.float32)


def _random_colour(rng: np.random.Generator, sat: tuple[float, float] = (0.15, 0.8),
                   val: tuple[float, float] = (0.25, 0.95)) -> np.ndarray:
    """One RGB colour (3,) float32 in [0, 255] from a random hue, saturation and value."""
    hsv = np.array([[[rng.uniform(0, 180), rng.uniform(*sat) * 255, rng.uniform(*val) * 255]]], np.float32)
    return cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB)[0, 0].astype(np.float32)


def _palette_map(rng: np.random.Generator, noise: np.ndarray, n: int = 3) -> np.ndarray:
    """Map unit-std noise (T, T) through a random piecewise-linear palette of n colours -> (T, T, 3)."""
    colours = np.stack([_random_colour(rng) for _ in range(n)])  # (n, 3)
    x = np.clip(noise * 0.3 + 0.5, 0.0, 1.0) * (n - 1)
    i = np.minimum(x.astype(np.int64), n - 2)
    w = (x - i)[..., None]
    return colours[i] * (1 - w) + colours[i + 1] * w


def _grain(rng: np.random.Generator, size: int, strength: float) -> np.ndarray:
    """Fine multiplicative detail (T, T, 1) around 1: texture for the flow at the finest scale."""
    return (1.0 + strength * fractal_noise(rng, size, rng.uniform(0.8, 1.4)))[..., None]


def _noise_texture(rng: np.random.Generator, size: int) -> np.ndarray:
    base = _palette_map(rng, fractal_noise(rng, size, rng.uniform(2.2, 3.0)))
    detail = 1.0 + 0.25 * fractal_noise(rng, size, rng.uniform(1.2, 1.8))[..., None]
    return base * detail


def _checker_texture(rng: np.random.Generator, size: int) -> np.ndarray:
    period = int(rng.choice([8, 16, 32, 64]))
    n = size // period
    a, b = _random_colour(rng), _random_colour(rng)
    cells = (np.add.outer(np.arange(n), np.arange(n)) % 2).astype(np.float32)[..., None]
    jitter = rng.uniform(0.8, 1.2, size=(n, n, 3)).astype(np.float32)
    grid = (a * (1 - cells) + b * cells) * jitter  # (n, n, 3)
    tex = np.repeat(np.repeat(grid, period, axis=0), period, axis=1)
    return tex * (1.0 + 0.2 * fractal_noise(rng, size, 1.8)[..., None])


def _stripes_texture(rng: np.random.Generator, size: int) -> np.ndarray:
    # Integer wave numbers keep the pattern periodic over the tile.
    kx, ky = int(rng.integers(0, 6)), int(rng.integers(1, 12))
    if rng.random() < 0.5:
        kx, ky = ky, kx
    y, x = np.mgrid[0:size, 0:size].astype(np.float32) / size
    phase = 2 * np.pi * (kx * x + ky * y) + 1.5 * fractal_noise(rng, size, 2.5)
    wave = np.sin(phase)
    if rng.random() < 0.5:
        wave = np.tanh(4 * wave)  # square-ish stripes
    w = (wave * 0.5 + 0.5)[..., None]
    a, b = _random_colour(rng), _random_colour(rng)
    return (a * (1 - w) + b * w) * (1.0 + 0.2 * fractal_noise(rng, size, 1.6)[..., None])


def _blobs_texture(rng: np.random.Generator, size: int) -> np.ndarray:
    tex = np.ascontiguousarray(_noise_texture(rng, size))
    n = int(rng.integers(40, 160))
    for _ in range(n):
        cx, cy = rng.uniform(0, size, size=2)
        ax = int(max(2, size * rng.uniform(0.01, 0.12) ** 1.2 * 2))
        ay = int(max(2, ax * rng.uniform(0.4, 1.0)))
        angle = float(rng.uniform(0, 180))
        colour = tuple(float(c) for c in _random_colour(rng))
        # Draw every copy that can overlap the tile so the blob wraps across the seams.
        for dx in (-size, 0, size):
            for dy in (-size, 0, size):
                cv2.ellipse(tex, (int(cx + dx), int(cy + dy)), (ax, ay), angle, 0, 360, colour, -1, cv2.LINE_AA)
    return tex * (1.0 + 0.1 * fractal_noise(rng, size, 1.5)[..., None])


def _bricks_texture(rng: np.random.Generator, size: int) -> np.ndarray:
    h = int(rng.choice([8, 16, 32]))
    w = 2 * h
    rows, cols = size // h, size // w
    base = _random_colour(rng)
    mortar = _random_colour(rng, sat=(0.0, 0.2), val=(0.5, 0.9))
    colours = base * rng.uniform(0.7, 1.3, size=(rows, cols, 1)).astype(np.float32)  # (rows, cols, 3)
    y, x = np.mgrid[0:size, 0:size]
    row = y // h
    shift = (row % 2) * (w // 2)  # rows is even, so the offset pattern tiles vertically too
    col = ((x + shift) // w) % cols
    tex = colours[row, col]
    line = max(1, h // 8)
    is_mortar = ((y % h) < line) | (((x + shift) % w) < line)
    tex[is_mortar] = mortar
    return tex * (1.0 + 0.15 * fractal_noise(rng, size, 1.7)[..., None])


def _sky_texture(rng: np.random.Generator, size: int) -> np.ndarray:
    clouds = fractal_noise(rng, size, rng.uniform(2.2, 3.0))
    lum = 0.75 + 0.25 * np.tanh(clouds)
    return np.repeat((lum * 255.0)[..., None], 3, axis=2)


_MAKERS = {TextureKind.NOISE: _noise_texture, TextureKind.CHECKER: _checker_texture,
           TextureKind.STRIPES: _stripes_texture, TextureKind.BLOBS: _blobs_texture,
           TextureKind.BRICKS: _bricks_texture, TextureKind.SKY: _sky_texture}


def make_texture(rng: np.random.Generator, kind: TextureKind, size: int = TILE) -> np.ndarray:
    """One tileable texture of the given kind, (size, size, 3) uint8 RGB; size a multiple of 64."""
    if size % 64:
        raise ValueError(f"texture size must be a multiple of 64, got {size}")
    tex = _MAKERS[TextureKind(kind)](rng, size)
    if kind != TextureKind.SKY:
        tex = tex * _grain(rng, size, 0.12)
    return np.clip(tex, 0, 255).astype(np.uint8)


class TextureAtlas:
    """All textures of a scene in one mip-mapped atlas; ``sample`` looks up many texels at once."""

    def __init__(self, textures: list[np.ndarray]):
        if not textures:
            raise ValueError("TextureAtlas needs at least one texture")
        size = textures[0].shape[0]
        if size < 2 * MIN_TILE or size & (size - 1):
            raise ValueError(f"texture size must be a power of two >= {2 * MIN_TILE}, got {size}")
        if any(t.shape != (size, size, 3) or t.dtype != np.uint8 for t in textures):
            raise ValueError(f"textures must all be ({size}, {size}, 3) uint8, got "
                             f"{sorted({(t.shape, str(t.dtype)) for t in textures})}")
        self.size = size
        self.count = len(textures)
        self.grid = int(np.ceil(np.sqrt(self.count)))
        self.levels: list[np.ndarray] = []
        tiles = list(textures)
        while True:
            self.levels.append(self._pack(tiles))
            if tiles[0].shape[0] // 2 < MIN_TILE:
                break
            # 2x2 box averaging keeps each tile periodic.
            tiles = [cv2.resize(t, (t.shape[1] // 2, t.shape[0] // 2), interpolation=cv2.INTER_AREA) for t in tiles]

    @property
    def max_level(self) -> int:
        return len(self.levels) - 1

    def _pack(self, tiles: list[np.ndarray]) -> np.ndarray:
        t = tiles[0].shape[0] + 2
        atlas = np.zeros((self.grid * t, self.grid * t, 3), np.uint8)
        for k, tile in enumerate(tiles):
            r, c = divmod(k, self.grid)
            atlas[r * t:(r + 1) * t, c * t:(c + 1) * t] = np.pad(tile, ((1, 1), (1, 1), (0, 0)), mode="wrap")
        return atlas

    def sample(self, tex: np.ndarray, u: np.ndarray, v: np.ndarray, level: np.ndarray) -> np.ndarray:
        """Trilinear lookup. tex (N,) int texture ids; u, v (N,) finest-level texel coordinates (column,
        row; any real value, wrapped); level (N,) mip level (0 = finest, fractional blends two).
        Returns (N, 3) float32 RGB in [0, 255]."""
        n = tex.shape[0]
        out = np.empty((n, 3), np.float32)
        if n == 0:
            return out
        level = np.clip(level, 0.0, self.max_level)
        # Lower level of the blend: at most max_level - 1, so that lo + 1 exists (frac reaches 1 at the top).
        lo = np.minimum(np.floor(level).astype(np.int64), self.max_level - 1)
        frac = np.clip(level - lo, 0.0, 1.0).astype(np.float32)[:, None]
        # Wrap once at the finest level; the coarser levels' tiles divide it exactly.
        u = np.mod(u, self.size)
        v = np.mod(v, self.size)
        u[u >= self.size] = 0.0  # np.mod of a tiny negative number can round up to size itself
        v[v >= self.size] = 0.0
        # Group the pixels by their lower level; each group reads that level and the next.
        order = np.argsort(lo, kind="stable")
        bounds = np.searchsorted(lo[order], np.arange(self.max_level + 2))
        for lev in range(self.max_level):
            idx = order[bounds[lev]:bounds[lev + 1]]
            if idx.size == 0:
                continue
            t, ui, vi = tex[idx], u[idx], v[idx]
            lower = self._lookup(lev, t, ui, vi)
            upper = self._lookup(lev + 1, t, ui, vi)
            out[idx] = lower + frac[idx] * (upper - lower)
        return out

    def _lookup(self, lev: int, tex: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Bilinear taps of one level; u, v already wrapped into [0, size)."""
        tile = self.size >> lev
        r, c = np.divmod(tex, self.grid)
        scale = 1.0 / (1 << lev)
        # Texel centres sit at i + 0.5; cv2.remap puts them at integers, hence the -0.5; +1 skips the border.
        mx = c * (tile + 2) + 0.5 + u * scale
        my = r * (tile + 2) + 0.5 + v * scale
        n = tex.shape[0]
        cols = 1024  # cv2.remap wants both map sides below 32767
        pad = (-n) % cols
        mx = np.pad(mx.astype(np.float32), (0, pad)).reshape(-1, cols)
        my = np.pad(my.astype(np.float32), (0, pad)).reshape(-1, cols)
        res = cv2.remap(self.levels[lev], mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return res.reshape(-1, 3)[:n].astype(np.float32)
