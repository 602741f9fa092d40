"""MVOFormer's DINOv3 input size (``Tool/Utils/utils.py: resize_with_aspect_ratio``, target 518, multiple 16).

numpy only, so that the runtime can size its inputs without torch. The official code computes
``scale = min(518 / tensor([H, W]))`` and ``int(H * scale)`` in **float32** (a torch tensor of the default
dtype); float64 arithmetic gives another size for some inputs (368 x 851: float32 208 x 512, exact
224 x 512), so the same float32 operations are done here.
"""

from __future__ import annotations

import numpy as np

TARGET = 518
MULTIPLE = 16


def resize_policy(height: int, width: int, target: int = TARGET, multiple: int = MULTIPLE) -> tuple[int, int]:
    """(h, w) the image is resized to before DINOv3: aspect kept, longer side about ``target``,
    each side truncated and rounded down to a multiple of ``multiple``. 480 x 640 -> 384 x 512."""
    if height < 1 or width < 1:
        raise ValueError(f"resize_policy: image size must be positive, got {height}x{width}")
    h32, w32, t32 = np.float32(height), np.float32(width), np.float32(target)
    scale = min(t32 / h32, t32 / w32)  # float32, as the official torch tensor
    new_h = int(h32 * scale) // multiple * multiple
    new_w = int(w32 * scale) // multiple * multiple
    if new_h < multiple or new_w < multiple:
        raise ValueError(f"resize_policy: a {height}x{width} image resizes to {new_h}x{new_w}, "
                         f"below one {multiple}-pixel patch (aspect ratio too extreme)")
    return new_h, new_w
