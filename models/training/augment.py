"""Training augmentation: the official RandomResizeCropV2 and ColorJitter, drawn from an explicit RNG.

RandomResizeCropV2 (``Tool/Datasets/multi_dataset.py``, draws in ``Tool/Datasets/utils.py:
generate_random_scale_crop``), on a sample of size (h, w) for a target (th, tw):

1. resize by per-axis factors ``s_w, s_h ~ U[1, max_scale)`` (one factor if ``fix_ratio``), bilinear,
   ``align_corners=False``, output ``floor(h s_h) x floor(w s_w)``;
2. crop a window ``ceil(n / c)`` with ``c ~ U[1, 1.5)`` per axis, at a random position (or centred);
3. if the window is smaller than the target, upscale it by ``max(th / crop_h, tw / crop_w)`` (rounded size);
4. centre-crop to (th, tw).

Images and flow take the same resampling; flow values are multiplied by the per-axis scale and the
intrinsics follow: ``fx' = fx r_x``, ``cx' = (cx s_w - x1) r_2x - x2``. One deliberate difference: the
official code scales flow and intrinsics by the requested step-3 factor while resampling to the rounded
size; here both use the realised ratio ``size_2 / crop`` (within 1/crop of it), so flow, image and
intrinsics agree exactly. And a window that would pass the resized image's last pixel (``ceil(n / c) >
floor(n)``, about 1 % of draws) is shortened to fit, where the official code would hit its "safety net"
and stretch the short crop to the target without updating the intrinsics. Images are resampled in
float32 (the official resamples uint8 tensors, rounding to integers).

ColorJitter: factors ``1 + U(-1, 1) * delta`` for brightness, contrast, saturation (drawn only where
delta > 0, in that order), **the same factors on both frames**: ``x *= b``; ``x = (x - mean_c) * c + mean_c``
with per-channel means of each image; ``x = (x - grey) * s + grey`` (ITU-R 601 grey); clamp to [0, 255].

Every draw comes from the ``numpy.random.Generator`` passed in, so a sample's augmentation depends on
(seed, epoch, index) only: the same in any DataLoader worker and after a resume.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from mvoformer.models.training.config import AugmentConfig

CROP_RANGE = 0.5  # crop factor c ~ 1 + 0.5 * U[0, 1)


@dataclass(frozen=True)
class CropPlan:
    """One RandomResizeCropV2 draw for a (h, w) sample and a (th, tw) target."""

    scale_w: float  # step 1 resize factors
    scale_h: float
    x1: int  # step 2 window, in the resized image
    y1: int
    crop_w: int
    crop_h: int
    size_2: tuple[int, int]  # (h, w) of the window after step 3 (== (crop_h, crop_w) when not upscaled)
    x2: int  # step 4 centre-crop offsets
    y2: int
    target: tuple[int, int]  # (th, tw)

    @property
    def ratio(self) -> tuple[float, float]:
        """Total (x, y) scale from the input sample to the output: what flow values are multiplied by."""
        return (self.scale_w * self.size_2[1] / self.crop_w, self.scale_h * self.size_2[0] / self.crop_h)

    def intrinsics(self, k: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy) of the input -> of the output."""
        fx, fy, cx, cy = k
        r2x, r2y = self.size_2[1] / self.crop_w, self.size_2[0] / self.crop_h
        return (fx * self.scale_w * r2x, fy * self.scale_h * r2y,
                (cx * self.scale_w - self.x1) * r2x - self.x2, (cy * self.scale_h - self.y1) * r2y - self.y2)


def draw_crop(rng: np.random.Generator, size: tuple[int, int], target: tuple[int, int], max_scale: float = 2.5,
              keep_center: bool = False, fix_ratio: bool = False) -> CropPlan:
    """The official draw (same order and formulas), from ``rng``."""
    h, w = size
    th, tw = target
    scale_w = rng.random() * (max_scale - 1) + 1
    scale_h = scale_w if fix_ratio else rng.random() * (max_scale - 1) + 1
    n_w, n_h = scale_w * w, scale_h * h
    # ceil(n / c) can pass floor(n), the resized size, when c is close to 1: keep the window inside.
    crop_w = min(int(math.ceil(n_w / (CROP_RANGE * rng.random() + 1.0))), int(math.floor(n_w)))
    crop_h = min(int(math.ceil(n_h / (CROP_RANGE * rng.random() + 1.0))), int(math.floor(n_h)))
    if keep_center:
        x1, y1 = int((n_w - crop_w) / 2), int((n_h - crop_h) / 2)
    else:  # random.randint(0, n) includes n
        x1 = int(rng.integers(0, int(n_w - crop_w) + 1))
        y1 = int(rng.integers(0, int(n_h - crop_h) + 1))
    up = max(th / crop_h, tw / crop_w)
    size_2 = (int(round(crop_h * up)), int(round(crop_w * up))) if up > 1 else (crop_h, crop_w)
    x2, y2 = int((size_2[1] - tw) / 2), int((size_2[0] - th) / 2)
    return CropPlan(scale_w, scale_h, x1, y1, crop_w, crop_h, size_2, x2, y2, (th, tw))


def resize_crop(x: Tensor, plan: CropPlan) -> Tensor:
    """(C, h, w) float -> (C, th, tw): steps 1-4 on every channel (values untouched: scale flow after)."""
    th, tw = plan.target
    # scale_factor (not size) so that the source coordinates use s exactly, as the official call does.
    y = F.interpolate(x[None], scale_factor=(plan.scale_h, plan.scale_w), mode="bilinear", align_corners=False)
    y = y[:, :, plan.y1:plan.y1 + plan.crop_h, plan.x1:plan.x1 + plan.crop_w]
    if plan.size_2 != (plan.crop_h, plan.crop_w):
        y = F.interpolate(y, size=plan.size_2, mode="bilinear", align_corners=False)
    y = y[0, :, plan.y2:plan.y2 + th, plan.x2:plan.x2 + tw]
    if tuple(y.shape[1:]) != (th, tw):  # cannot happen by construction; a wrong plan is a bug
        raise RuntimeError(f"resize_crop produced {tuple(y.shape[1:])}, not {plan.target}: {plan}")
    return y


def jitter_factors(rng: np.random.Generator, brightness: float, contrast: float,
                   saturation: float) -> tuple[float, float, float]:
    """(b, c, s), each 1 + U(-1, 1) * delta; no draw where delta is 0 (as the official _rand_factor)."""
    def factor(delta: float) -> float:
        return 1.0 + (rng.random() * 2 - 1) * delta if delta > 0 else 1.0

    b = factor(brightness)
    c = factor(contrast)
    s = factor(saturation)
    return b, c, s


def color_jitter(image: Tensor, factors: tuple[float, float, float]) -> Tensor:
    """(3, H, W) RGB float in [0, 255] -> jittered, clamped to [0, 255]. A factor of 1 is skipped."""
    b, c, s = factors
    x = image
    if b != 1.0:
        x = x * b
    if c != 1.0:
        mean = x.mean(dim=(1, 2), keepdim=True)  # per channel, as the official
        x = (x - mean) * c + mean
    if s != 1.0:
        grey = (0.299 * x[0] + 0.587 * x[1] + 0.114 * x[2]).unsqueeze(0)  # (1, H, W)
        x = (x - grey) * s + grey
    return x.clamp(0.0, 255.0)


def augment_pair(img1: Tensor, img2: Tensor, flow: Tensor | None, k: tuple[float, float, float, float],
                 config: AugmentConfig, rng: np.random.Generator, target: tuple[int, int]
                 ) -> tuple[Tensor, Tensor, Tensor | None, tuple[float, float, float, float]]:
    """Resize-crop (both frames and the flow alike) then colour-jitter (both frames alike).

    img1, img2 (3, h, w) float RGB [0, 255]; flow (2, h, w) pixels or None; k = (fx, fy, cx, cy).
    Returns the (3, th, tw) frames, the (2, th, tw) flow (values rescaled) and the new intrinsics.
    """
    plan = draw_crop(rng, tuple(img1.shape[1:]), target, config.max_scale, config.keep_center, config.fix_ratio)
    stack = torch.cat([img1, img2] + ([flow] if flow is not None else []), dim=0)  # (6 or 8, h, w)
    out = resize_crop(stack, plan)
    img1, img2 = out[:3], out[3:6]
    if flow is not None:
        rx, ry = plan.ratio
        flow = out[6:8] * torch.tensor([rx, ry], dtype=out.dtype).view(2, 1, 1)
    factors = jitter_factors(rng, config.brightness, config.contrast, config.saturation)
    return color_jitter(img1, factors), color_jitter(img2, factors), flow, plan.intrinsics(k)
