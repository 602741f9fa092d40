"""Training frames as the runtime prepares them: decode, RGB float [0, 255], resize + centre crop to the input size.

The same decoding as ``runtime.frames.FrameSource`` (``cv2.IMREAD_UNCHANGED``: a 16-bit frame stays 16-bit
for ``to_rgb_float``'s /257) and the same functions as ``runtime.preprocess`` (``to_rgb_float``,
``CropTransform`` with the COVER policy), so a model trained here sees, at its input size, the frames,
intrinsics and DIS flow the runtime gives it.
Stored flows (at the frames' size) are resampled with the frames and scaled by the same factor.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mvoformer.models.training.layout import TrainingDataError
from mvoformer.runtime.dis_flow import grey_u8
from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.preprocess import CropTransform, ResizePolicy, to_rgb_float


def fit_transform(size: tuple[int, int], input_size: tuple[int, int]) -> CropTransform:
    """The runtime's resize + centre crop from a sequence's (H, W) to the model's input (H, W)."""
    return CropTransform.fit(tuple(size), tuple(input_size), ResizePolicy.COVER)


def read_frame(path: Path, fit: CropTransform) -> np.ndarray:
    """(th, tw, 3) float32 RGB in [0, 255]: decoded as the runtime decodes, BGR -> RGB, resize + crop."""
    # IMREAD_COLOR would cut 16-bit frames to 8 bits (v >> 8) where the runtime scales them (v / 257).
    decoded = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if decoded is None:
        raise TrainingDataError(f"{path}: not a readable image")
    return np.ascontiguousarray(fit.apply(to_rgb_float(decoded, bgr=True)))


def fit_flow(flow: np.ndarray, fit: CropTransform) -> np.ndarray:
    """(H, W, 2) flow at the frames' size -> (th, tw, 2) at the input size, values scaled with the frames."""
    flow = np.asarray(flow, dtype=np.float32)
    if fit.scale == 1.0 and fit.resized == fit.src_size and fit.offset == (0, 0):
        return flow
    return np.ascontiguousarray(fit.apply(flow) * np.float32(fit.scale))


def fit_intrinsics(k: tuple[float, float, float, float], fit: CropTransform) -> tuple[float, float, float, float]:
    return fit.intrinsics(Intrinsics(*k)).as_tuple()


def grey(frame: np.ndarray) -> np.ndarray:
    """(H, W, 3) RGB float -> (H, W) uint8, the runtime's ``grey_u8`` (the DIS input)."""
    return grey_u8(frame.transpose(2, 0, 1))
