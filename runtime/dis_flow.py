"""OpenCV's DIS optical flow as a weight-free flow source, computed the same way in training and at run time.

The default model is trained on flow from this exact function (same preset, same grey conversion, same
input size), so its inputs at run time follow the training distribution.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from enum import Enum

import cv2
import numpy as np

PRESETS = {"ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST, "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
           "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}
DISPreset = Enum("DISPreset", {name.upper(): name for name in PRESETS}, type=str)  # the commands' choices


@dataclass(frozen=True)
class DISParams:
    preset: str = "medium"
    # Larger patches and more refinement than the preset for textureless indoor scenes; None keeps the preset's.
    finest_scale: int | None = None
    variational_iterations: int | None = None

    @classmethod
    def from_manifest(cls, d: dict) -> DISParams:
        known = {k: d[k] for k in ("preset", "finest_scale", "variational_iterations") if k in d}
        return cls(**known)

    def to_manifest(self) -> dict:
        return asdict(self)


def grey_u8(image: np.ndarray) -> np.ndarray:
    """(1, 3, H, W) or (3, H, W) float RGB in [0, 255] -> (H, W) uint8 grey (ITU-R 601, as cv2)."""
    rgb = image.reshape(3, image.shape[-2], image.shape[-1])
    g = 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]
    return np.clip(np.rint(g), 0, 255).astype(np.uint8)


class DISFlow:
    """Flow from frame t-1 to frame t, (1, 2, H, W) float32 pixels, like the Sea-RAFT graph's output."""

    def __init__(self, params: DISParams = DISParams()):
        if params.preset not in PRESETS:
            raise ValueError(f"DIS preset must be one of {sorted(PRESETS)}, got '{params.preset}'")
        self.params = params
        self.dis = cv2.DISOpticalFlow_create(PRESETS[params.preset])
        if params.finest_scale is not None:
            self.dis.setFinestScale(int(params.finest_scale))
        if params.variational_iterations is not None:
            self.dis.setVariationalRefinementIterations(int(params.variational_iterations))

    def __call__(self, grey_prev: np.ndarray, grey_cur: np.ndarray) -> np.ndarray:
        flow = self.dis.calc(grey_prev, grey_cur, None)  # (H, W, 2)
        return np.ascontiguousarray(flow.transpose(2, 0, 1)[None], dtype=np.float32)
