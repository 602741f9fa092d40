"""A small KITTI-layout sequence folder written from frames: calibration frames for reduced-precision tests.

Real frames are in ../shared/data, which a user's checkout lacks; these are the textured frames moving
(+3, +2) px per frame that the exporter's parity examples use (``export.registry.textured_frames``), so the
fast suite calibrates on frames of its own, rendered a little larger than the tiny models' input (the
preprocessing resizes and crops, as for a real clip).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

CLIP_SIZE = (150, 190)  # (height, width): larger than tiny_models.TINY_SIZE in both axes
FOCAL = 120.0


def write_kitti_clip(folder: str | Path, count: int = 8, size: tuple[int, int] = CLIP_SIZE, seed: int = 5) -> Path:
    """``folder`` with ``image_2/000000.png``... (BGR), ``calib.txt`` (P2) and ``times.txt`` (10 Hz)."""
    from mvoformer.export.registry import textured_frames

    folder = Path(folder)
    (folder / "image_2").mkdir(parents=True, exist_ok=True)
    frames = textured_frames(count, *size, seed=seed).numpy().astype(np.uint8)  # (N, 3, H, W) RGB
    for i, frame in enumerate(frames):
        cv2.imwrite(str(folder / "image_2" / f"{i:06d}.png"), cv2.cvtColor(frame.transpose(1, 2, 0), cv2.COLOR_RGB2BGR))
    h, w = size
    row = f"{FOCAL} 0 {w / 2} 0 0 {FOCAL} {h / 2} 0 0 0 1 0"
    (folder / "calib.txt").write_text("".join(f"P{c}: {row}\n" for c in range(4)))
    (folder / "times.txt").write_text("".join(f"{i / 10:.6f}\n" for i in range(count)))
    return folder
