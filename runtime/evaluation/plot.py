"""Top-down plot of aligned trajectories, drawn with OpenCV (the runtime has no matplotlib).

The view plane is spanned by the two world axes along which the trajectories extend the most (x-z for
a KITTI drive, x-y for a TUM or EuRoC room); both axes share one scale (equal aspect), with ticks,
labels, a legend and the start of each trajectory marked.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from mvoformer.runtime.evaluation.errors import EvaluationError

AXIS_NAMES = ("x", "y", "z")
GT_COLOUR = (70, 70, 70)  # BGR dark grey
EST_COLOURS = ((200, 110, 20), (30, 30, 210), (40, 160, 40), (160, 40, 160))  # blue, red, green, purple
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_MARGIN = {"left": 100, "right": 30, "top": 50, "bottom": 70}


def choose_plane(points: np.ndarray) -> tuple[int, int]:
    """(N, 3) points -> the two axes with the largest extents, in axis order (e.g. (0, 2) for x-z)."""
    extent = np.ptp(np.asarray(points, dtype=np.float64).reshape(-1, 3), axis=0)
    first, second = np.argsort(-extent, kind="stable")[:2]
    return tuple(sorted((int(first), int(second))))  # type: ignore[return-value]


def nice_step(span: float, target_ticks: int = 6) -> float:
    """A 1/2/5 x 10^k tick step giving about ``target_ticks`` ticks over ``span``."""
    if not span > 0:
        return 1.0
    raw = span / target_ticks
    power = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 5.0, 10.0):
        if raw <= m * power:
            return m * power
    return 10.0 * power


def _tick_label(value: float, step: float) -> str:
    decimals = max(0, -int(math.floor(math.log10(step)))) if step < 1 else 0
    return f"{value:.{decimals}f}"


def plot_trajectories(path: str | Path, gt_positions: np.ndarray | None, estimates: Sequence[tuple[str, np.ndarray]],
                      title: str = "", size: tuple[int, int] = (900, 800), gt_label: str = "ground truth") -> Path:
    """Write a PNG: ``gt_positions`` (N, 3) (or None: no reference) and each (label, (M, 3)) estimate,
    top-down.

    size: (width, height) in pixels. Returns the path written.
    """
    reference = [] if gt_positions is None else [
        (gt_label, np.asarray(gt_positions, dtype=np.float64).reshape(-1, 3), GT_COLOUR, 2)]
    curves = reference + [
        (label, np.asarray(p, dtype=np.float64).reshape(-1, 3), EST_COLOURS[k % len(EST_COLOURS)], 2)
        for k, (label, p) in enumerate(estimates)]
    everything = np.concatenate([c[1] for c in curves])
    u, v = choose_plane(everything)
    width, height = size
    x0, x1 = _MARGIN["left"], width - _MARGIN["right"]
    y0, y1 = _MARGIN["top"], height - _MARGIN["bottom"]
    lo, hi = everything[:, [u, v]].min(axis=0), everything[:, [u, v]].max(axis=0)
    span = np.maximum(hi - lo, 1e-9)
    scale = 0.95 * min((x1 - x0) / span[0], (y1 - y0) / span[1])  # pixels per metre, both axes
    centre = (lo + hi) / 2.0
    pc = np.array([(x0 + x1) / 2.0, (y0 + y1) / 2.0])

    def to_px(points: np.ndarray) -> np.ndarray:
        # image rows grow downwards, so the vertical world axis is flipped
        return np.stack([pc[0] + (points[:, 0] - centre[0]) * scale,
                         pc[1] - (points[:, 1] - centre[1]) * scale], axis=1)

    img = np.full((height, width, 3), 255, np.uint8)
    _draw_axes(img, to_px, scale, centre, pc, (x0, y0, x1, y1), (AXIS_NAMES[u], AXIS_NAMES[v]))
    for _, pts, colour, thick in curves:
        px = to_px(pts[:, [u, v]])
        fixed = np.round(px * 16).astype(np.int32).reshape(-1, 1, 2)  # 4 fractional bits (shift=4)
        cv2.polylines(img, [fixed], False, colour, thick, cv2.LINE_AA, shift=4)
        start = tuple(int(c) for c in np.round(px[0]))
        cv2.circle(img, start, 6, colour, 2, cv2.LINE_AA)
    _draw_legend(img, [(c[0], c[2]) for c in curves], (x0, y0))
    if title:
        cv2.putText(img, title, (x0, 32), _FONT, 0.65, (0, 0, 0), 1, cv2.LINE_AA)
    path = Path(path)
    ok = cv2.imwrite(str(path), img)
    if not ok:
        raise EvaluationError(f"{path}: could not write the plot (is the folder there, is the name .png?)")
    return path


def _draw_axes(img, to_px, scale, centre, pc, box, names) -> None:
    x0, y0, x1, y1 = box
    black, grid = (0, 0, 0), (225, 225, 225)
    # World ranges visible in the box, then ticks at multiples of a shared step (equal aspect).
    u_lo, u_hi = centre[0] + (x0 - pc[0]) / scale, centre[0] + (x1 - pc[0]) / scale
    v_lo, v_hi = centre[1] - (y1 - pc[1]) / scale, centre[1] - (y0 - pc[1]) / scale
    step = nice_step(max(u_hi - u_lo, v_hi - v_lo))
    for value in np.arange(math.ceil(u_lo / step) * step, u_hi, step):
        x = int(round(to_px(np.array([[value, centre[1]]]))[0, 0]))
        cv2.line(img, (x, y0), (x, y1), grid, 1)
        cv2.line(img, (x, y1), (x, y1 + 6), black, 1)
        label = _tick_label(value, step)
        (tw, _), _ = cv2.getTextSize(label, _FONT, 0.45, 1)
        cv2.putText(img, label, (x - tw // 2, y1 + 22), _FONT, 0.45, black, 1, cv2.LINE_AA)
    for value in np.arange(math.ceil(v_lo / step) * step, v_hi, step):
        y = int(round(to_px(np.array([[centre[0], value]]))[0, 1]))
        cv2.line(img, (x0, y), (x1, y), grid, 1)
        cv2.line(img, (x0 - 6, y), (x0, y), black, 1)
        label = _tick_label(value, step)
        (tw, th), _ = cv2.getTextSize(label, _FONT, 0.45, 1)
        cv2.putText(img, label, (x0 - 10 - tw, y + th // 2), _FONT, 0.45, black, 1, cv2.LINE_AA)
    cv2.rectangle(img, (x0, y0), (x1, y1), black, 1)
    h_label, v_label = f"{names[0]} (m)", f"{names[1]} (m)"
    (tw, _), _ = cv2.getTextSize(h_label, _FONT, 0.55, 1)
    cv2.putText(img, h_label, ((x0 + x1) // 2 - tw // 2, y1 + 50), _FONT, 0.55, black, 1, cv2.LINE_AA)
    cv2.putText(img, v_label, (8, y0 - 12), _FONT, 0.55, black, 1, cv2.LINE_AA)


def _draw_legend(img, entries, corner) -> None:
    x, y = corner[0] + 12, corner[1] + 12
    widths = [cv2.getTextSize(label, _FONT, 0.5, 1)[0][0] for label, _ in entries]
    box_w, box_h = 50 + max(widths), 10 + 22 * len(entries)
    cv2.rectangle(img, (x, y), (x + box_w, y + box_h), (255, 255, 255), -1)
    cv2.rectangle(img, (x, y), (x + box_w, y + box_h), (150, 150, 150), 1)
    for k, (label, colour) in enumerate(entries):
        yy = y + 16 + 22 * k
        cv2.line(img, (x + 8, yy - 4), (x + 36, yy - 4), colour, 3, cv2.LINE_AA)
        cv2.putText(img, label, (x + 42, yy), _FONT, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
