"""Each track's first patch, aligned to every new image under an affine warp.

Frame-to-frame Lucas-Kanade (OpenCV's is translation-only) drifts along a track: every step's error adds up,
and in forward motion the patch grows, which a translation-only model fits with a bias. Aligning the patch
the track started on (its template) to the new image, with an affine warp and normalised intensities,
removes both: the error no longer accumulates. Inverse compositional Gauss-Newton (Baker & Matthews,
"Lucas-Kanade 20 Years On", 2004): the template's steepest-descent images and Hessian are computed once per
track, so an iteration is one remap of all patches and one batched product. Written here because OpenCV has
no batched affine patch tracker (``findTransformECC`` aligns one image pair per call: 300 calls a frame).
"""

from __future__ import annotations

import cv2
import numpy as np


STEP_PX = 0.01  # the alignment stops where a step moves the centre less than this (px)


def _inverse_2x2(m: np.ndarray) -> np.ndarray:
    """(n, 2, 2) -> inverses; a singular one gives infinities (numpy's batched inverse raises for all)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        det = m[:, 0, 0] * m[:, 1, 1] - m[:, 0, 1] * m[:, 1, 0]
        return np.stack([np.stack([m[:, 1, 1], -m[:, 0, 1]], 1), np.stack([-m[:, 1, 0], m[:, 0, 0]], 1)], 1) / det[:, None, None]


def _normalised(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, P2) patch intensities -> zero mean, unit RMS per patch (gain and bias drop out), and the RMS (N, 1)."""
    values = values - values.mean(axis=1, keepdims=True)
    rms = np.sqrt((values ** 2).mean(axis=1, keepdims=True)) + 1e-6
    return values / rms, rms


class _Frame:
    """One frame as the templates read it: float32 intensities, and their gradients once a template is taken
    on it (alignment, restarts and new tracks of a frame share them)."""

    def __init__(self, grey: np.ndarray):
        self.grey = grey
        self.values = grey.astype(np.float32)
        self._gradients: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def gradients(self) -> tuple[np.ndarray, np.ndarray]:
        if self._gradients is None:
            self._gradients = (cv2.Scharr(self.values, cv2.CV_32F, 1, 0) / 32.0,
                               cv2.Scharr(self.values, cv2.CV_32F, 0, 1) / 32.0)
        return self._gradients


class AffinePatches:
    """Templates of N tracks, in the tracks' order: warps (N, 2, 3) from template offsets to the newest image,
    normalised template intensities (N, P2) and the Gauss-Newton gain (N, 6, P2) of each."""

    def __init__(self, side: int):
        half = side // 2
        gy, gx = np.mgrid[-half:half + 1, -half:half + 1].astype(np.float32)
        self.offsets = np.stack([gx.ravel(), gy.ravel(), np.ones(gx.size, np.float32)])  # (3, P2)
        self.warps = np.zeros((0, 2, 3), np.float32)
        self.templates = np.zeros((0, gx.size), np.float32)
        self.gains = np.zeros((0, 6, gx.size), np.float32)
        self._frame: _Frame | None = None

    def _read(self, grey: np.ndarray) -> _Frame:
        """The (H, W) image as a `_Frame`, the same one for every call on the same array."""
        if self._frame is None or self._frame.grey is not grey:
            self._frame = _Frame(grey)
        return self._frame

    def __len__(self) -> int:
        return self.warps.shape[0]

    def keep(self, keep: np.ndarray) -> None:
        self.warps, self.templates, self.gains = self.warps[keep], self.templates[keep], self.gains[keep]

    def _sample(self, image: np.ndarray, warps: np.ndarray) -> np.ndarray:
        """(H, W) float32 image at the warped offsets of (N, 2, 3) warps -> (N, P2)."""
        if warps.shape[0] == 0:
            return np.zeros((0, self.offsets.shape[1]), np.float32)
        xy = warps @ self.offsets  # (N, 2, P2)
        return cv2.remap(image, xy[:, 0], xy[:, 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def templated(self, grey: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Templates centred on (n, 2) pixels of an (H, W) image: (warps, templates, gains) for them."""
        frame = self._read(grey)
        image, (image_gx, image_gy) = frame.values, frame.gradients
        n = xy.shape[0]
        warps = np.zeros((n, 2, 3), np.float32)
        warps[:, 0, 0] = warps[:, 1, 1] = 1.0
        warps[:, :, 2] = xy
        templates, rms = _normalised(self._sample(image, warps))
        gx = self._sample(image_gx, warps) / rms  # (n, P2)
        gy = self._sample(image_gy, warps) / rms
        x, y = self.offsets[0], self.offsets[1]
        # d(warped offset) / d(a11, a12, a21, a22, tx, ty), times the image gradient
        steepest = np.stack([gx * x, gx * y, gy * x, gy * y, gx, gy], axis=1)  # (n, 6, P2)
        hessian = steepest @ steepest.transpose(0, 2, 1)  # (n, 6, 6)
        gains = np.linalg.pinv(hessian.astype(np.float64)).astype(np.float32) @ steepest
        return warps, templates, gains

    def add(self, grey: np.ndarray, xy: np.ndarray) -> None:
        warps, templates, gains = self.templated(grey, xy)
        self.warps = np.concatenate([self.warps, warps])
        self.templates = np.concatenate([self.templates, templates])
        self.gains = np.concatenate([self.gains, gains])

    def restart(self, grey: np.ndarray, xy: np.ndarray, which: np.ndarray) -> None:
        """New templates for the tracks ``which`` (boolean), at their pixels ``xy`` (n, 2) of this image."""
        self.warps[which], self.templates[which], self.gains[which] = self.templated(grey, xy)

    def align(self, grey: np.ndarray, xy: np.ndarray, iterations: int) -> tuple[np.ndarray, np.ndarray]:
        """Each template aligned to the (H, W) image, starting from its last warp moved to the guess
        ``xy`` (N, 2): the new warps (N, 2, 3) (their centres are ``[:, :, 2]``) and the normalised
        cross-correlation there (N,). The caller stores the warps it keeps in ``warps``."""
        image = self._read(grey).values
        warps = self.warps.copy()
        warps[:, :, 2] = xy
        start = warps.copy()
        moving, lost = np.ones(len(self), bool), np.zeros(len(self), bool)
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging patch is caught below
            for _ in range(iterations):
                if not moving.any():
                    break
                # while most patches move, step all of them (a stopped one's step is zeroed): gathering the
                # moving ones' gains is a copy each time, dearer than the arithmetic it saves
                rows = slice(None) if moving.mean() > 0.5 else np.flatnonzero(moving)
                w = warps[rows]
                residual = _normalised(self._sample(image, w))[0] - self.templates[rows]  # (n, P2)
                step = (self.gains[rows] @ residual[:, :, None])[:, :, 0] * moving[rows, None]  # (n, 6)
                # inverse compositional: warp <- warp o step^-1, with step = [[I + D, t], [0, 1]]
                linear = w[:, :, :2] @ _inverse_2x2(np.eye(2, dtype=np.float32) + step[:, :4].reshape(-1, 2, 2))
                warps[rows] = np.concatenate([linear, w[:, :, 2:] - linear @ step[:, 4:, None]], axis=2)
                moving[rows] &= np.abs(step[:, 4:]).max(axis=1) > STEP_PX
                # a degenerate patch (no texture left, a singular step) diverged: it keeps its guess, fails
                lost |= ~np.isfinite(warps).all(axis=(1, 2)) | (np.abs(warps[:, :, :2]) > 100).any(axis=(1, 2))
                warps[lost], moving[lost] = start[lost], False
        ncc = (_normalised(self._sample(image, warps))[0] * self.templates).mean(axis=1)
        return warps, np.where(lost, -1.0, ncc)
