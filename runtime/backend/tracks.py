"""Point tracks through the flow the pipeline already computes, refined on the images.

A track starts on a corner (OpenCV's minimum-eigenvalue response, the strongest of its grid cell, so tracks
spread over the image and their number is bounded by the grid). Each new frame moves it by the flow
t-1 -> t sampled at its position (bilinear), then Lucas-Kanade (OpenCV) refines that guess between the two
frames: chained dense flow drifts (DIS underestimates motion by 0.5-2 % on our synthetic scenes, which
compounds into scale shrinkage), a patch alignment on the images does not. LK's result is then refined once
more by aligning the patch the track started on under an affine warp (`patches`), so that the steps' errors
do not add up along the track; where that alignment fails (a poor match, a jump away from LK's position, a
patch that collapsed) the track keeps LK's position and its template starts again there. A track ends where
it leaves the image, where LK fails or wanders off the flow's guess, where LK run backwards does not bring it
back (forward-backward check), where a backward flow (when the source has one) disagrees, or where the pose
network's uncertainty is high.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from mvoformer.runtime.backend.patches import AffinePatches
from mvoformer.runtime.motion import flow_hw2

REFERENCE_WIDTH = 320.0  # pixel thresholds below are for this image width and scale with it


@dataclass(frozen=True)
class TrackConfig:
    cell: int = 16  # px: one track per grid cell at most (300 at 320x240)
    min_corner: float = 0.02  # corner response, relative to the frame's strongest, for a cell to get a track
    border: float = 2.0  # px from the edge where tracks end
    lk_window: int = 15  # px
    lk_iterations: int = 20
    max_lk_shift: float = 2.0  # px between the flow's guess and LK's refinement
    fb_threshold: float = 0.75  # px: forward-backward disagreement that ends a track
    max_uncertainty: float = 1.5  # U of the pose network's uncertainty map (full model) above which tracks end
    # px at any frame size (0: LK alone): small enough for an affine warp to fit the scene under it; scaled with
    # the width it was worse (KITTI's native 493x370 crop and a 480x640 upsampling, replays: ATE 1.7x, 2.4x)
    template: int = 15
    template_iterations: int = 12
    min_ncc: float = 0.7  # normalised cross-correlation an aligned template needs
    max_template_shift: float = 3.0  # px between LK's position and the aligned template's
    max_area_change: float = 3.5  # factor by which a template's area may grow (or, inverted, shrink)


def sample(field: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Bilinear samples of an (H, W, C) float32 map at (N, 2) pixel positions -> (N, C)."""
    if xy.shape[0] == 0:
        return np.zeros((0, field.shape[2]), np.float32)
    m = xy.astype(np.float32).reshape(1, -1, 2)  # (1, N, 2)
    return cv2.remap(field, m[..., 0], m[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(-1, field.shape[2])


def sample_flow(flow: np.ndarray, xy: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A (1, 2, h, w) flow at (N, 2) pixels of (H, W) frames -> (N, 2) displacements in those frames' pixels:
    a flow computed on a coarser frame (the network's input, where the tracks run on a finer view of the
    same crop) is read where its pixel centres lie (as cv2.resize aligns them) and its vectors scaled."""
    h, w = flow.shape[-2:]
    if (h, w) == tuple(size):
        return sample(flow_hw2(flow), xy)
    factor = np.array([size[1] / w, size[0] / h])
    return sample(flow_hw2(flow), (xy + 0.5) / factor - 0.5) * factor


def sample_map(values: np.ndarray, xy: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A coarse (1, 1, h, w) map (the pose network's uncertainty) at (N, 2) pixels of the (H, W) frames
    -> (N,) float64, pixel centres aligned."""
    u = values.reshape(values.shape[-2:]).astype(np.float32)[:, :, None]  # (h, w, 1)
    cell = np.array([u.shape[1] / size[1], u.shape[0] / size[0]])
    return sample(u, (xy + 0.5) * cell - 0.5)[:, 0].astype(np.float64)


class Tracks:
    """The live tracks of a stream: ids (N,) ascending, positions xy (N, 2) in the latest frame and prev_xy
    (N, 2) in the one before."""

    def __init__(self, size: tuple[int, int], config: TrackConfig = TrackConfig()):
        self.height, self.width = size
        self.config = config
        self.px = self.width / REFERENCE_WIDTH
        self.cell = max(4, int(round(config.cell * self.px)))
        self.window = max(5, int(round(config.lk_window * self.px)) | 1)
        self.patches = AffinePatches(max(5, config.template | 1)) if config.template else None
        self.ids = np.zeros(0, np.int64)
        self.xy = np.zeros((0, 2))
        self.prev_xy = np.zeros((0, 2))
        self._next_id = 0

    def __len__(self) -> int:
        return self.ids.size

    @property
    def capacity(self) -> int:
        return (self.height // self.cell) * (self.width // self.cell)

    def _keep(self, keep: np.ndarray) -> None:
        self.ids, self.xy, self.prev_xy = self.ids[keep], self.xy[keep], self.prev_xy[keep]
        if self.patches is not None:
            self.patches.keep(keep)

    def _inside(self, xy: np.ndarray) -> np.ndarray:
        b = self.config.border
        return (xy[:, 0] >= b) & (xy[:, 0] <= self.width - 1 - b) & (xy[:, 1] >= b) & (xy[:, 1] <= self.height - 1 - b)

    def advance(self, flow: np.ndarray, grey_prev: np.ndarray, grey: np.ndarray, flow_back: np.ndarray | None = None,
                uncertainty: np.ndarray | None = None) -> None:
        """Move the tracks into the new frame. flow, flow_back: (1, 2, h, w) t-1 -> t and t -> t-1, on these
        frames or a coarser view of them (`sample_flow`); grey_prev, grey: (H, W) uint8; uncertainty:
        (1, 1, h, w) on the pose network's coarser grid."""
        c = self.config
        guess = self.xy + sample_flow(flow, self.xy, (self.height, self.width))
        keep = np.all(np.isfinite(guess), axis=1)
        guess = np.where(keep[:, None], guess, self.xy)
        new = guess
        if len(self):
            lk = dict(winSize=(self.window, self.window), maxLevel=1, flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
                      criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, c.lk_iterations, 0.01))
            p0 = self.xy.astype(np.float32).reshape(-1, 1, 2)
            p1, ok1, _ = cv2.calcOpticalFlowPyrLK(grey_prev, grey, p0, guess.astype(np.float32).reshape(-1, 1, 2), **lk)
            back, ok2, _ = cv2.calcOpticalFlowPyrLK(grey, grey_prev, p1, p0.copy(), **lk)
            new = p1.reshape(-1, 2).astype(np.float64)
            keep &= (ok1.ravel() == 1) & (ok2.ravel() == 1)
            keep &= np.linalg.norm(new - guess, axis=1) <= c.max_lk_shift * self.px
            keep &= np.linalg.norm(back.reshape(-1, 2) - self.xy, axis=1) <= c.fb_threshold * self.px
            if self.patches is not None:
                new = self._align_templates(grey, new, keep)
        keep &= self._inside(new)
        if flow_back is not None:
            returned = new + sample_flow(flow_back, new, (self.height, self.width))
            keep &= np.linalg.norm(returned - self.xy, axis=1) <= 2 * c.fb_threshold * self.px
        if uncertainty is not None:
            keep &= sample_map(uncertainty, new, (self.height, self.width)) <= c.max_uncertainty
        self.prev_xy, self.xy = self.xy, new
        self._keep(keep)

    def _align_templates(self, grey: np.ndarray, xy: np.ndarray, alive: np.ndarray) -> np.ndarray:
        """LK's positions (N, 2) refined by the tracks' templates; failed templates of tracks still ``alive``
        (N,) start again there (the others end in this frame)."""
        c = self.config
        warps, ncc = self.patches.align(grey, xy, c.template_iterations)
        area = np.linalg.det(warps[:, :, :2].astype(np.float64))
        ok = (ncc >= c.min_ncc) & (area > 1.0 / c.max_area_change) & (area < c.max_area_change)
        ok &= np.linalg.norm(warps[:, :, 2] - xy, axis=1) <= c.max_template_shift * self.px
        xy = np.where(ok[:, None], warps[:, :, 2].astype(np.float64), xy)
        self.patches.warps = np.where(ok[:, None, None], warps, self.patches.warps)
        again = ~ok & alive
        if again.any():
            self.patches.restart(grey, xy[again], again)
        return xy

    def kill(self, ids: np.ndarray) -> None:
        if ids.size:
            self._keep(~np.isin(self.ids, ids))

    def spawn(self, grey: np.ndarray) -> None:
        """Start a track at the strongest corner of every grid cell that has none."""
        c = self.cell
        gh, gw = self.height // c, self.width // c
        response = cv2.cornerMinEigenVal(grey, 3)[:gh * c, :gw * c]  # (H', W')
        cells = response.reshape(gh, c, gw, c).transpose(0, 2, 1, 3).reshape(gh, gw, c * c)
        best = cells.argmax(axis=2)  # (gh, gw)
        strength = np.take_along_axis(cells, best[..., None], axis=2)[..., 0]
        free = strength >= self.config.min_corner * max(float(strength.max()), 1e-12)
        if len(self):
            cx = np.clip((self.xy[:, 0] // c).astype(int), 0, gw - 1)
            cy = np.clip((self.xy[:, 1] // c).astype(int), 0, gh - 1)
            free[cy, cx] = False
        gy, gx = np.nonzero(free)
        by, bx = np.divmod(best[gy, gx], c)
        xy = np.stack([gx * c + bx, gy * c + by], axis=1).astype(np.float64)
        xy = xy[self._inside(xy)]
        ids = np.arange(self._next_id, self._next_id + xy.shape[0], dtype=np.int64)
        self._next_id += xy.shape[0]
        self.ids = np.concatenate([self.ids, ids])
        self.xy = np.concatenate([self.xy, xy])
        self.prev_xy = np.concatenate([self.prev_xy, xy])
        if self.patches is not None:
            self.patches.add(grey, xy)
