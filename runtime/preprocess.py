"""Frame preprocessing as the official evaluation path does it, with the intrinsics following every step.

Official path (``Tool/Datasets/utils.py: CropCenter``, ``make_intrinsics_layer``): frames are RGB floats in
[0, 255]; an image smaller than the target is upscaled (bilinear, half-pixel centres) by
``s = max(th/h, tw/w)`` to ``round(w*s) x round(h*s)``, then the centre ``th x tw`` is cropped at offsets
``int((w'-tw)/2), int((h'-th)/2)``; ``fx' = fx*s``, ``cx' = cx*s - x1``.

The official code never downscales, so a 1920x1080 video would be cut to its central 640x480. Our default
``ResizePolicy.COVER`` scales down as well (``s = th/h, tw/w`` maximum, whatever its size); for every input
no larger than the target in either axis (TartanAir, KITTI, EuRoC, TUM) the two policies are identical.
Downscaling uses OpenCV's INTER_AREA (antialiased); upscaling INTER_LINEAR on float32, torch's bilinear
(align_corners=False) up to float rounding: at most ~0.02 grey levels, far below the uint8 step of the
input (a hand-written copy of torch's arithmetic still differs by 0.002 and is 15x slower).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import cv2
import numpy as np

from mvoformer.runtime.camera import Intrinsics, check_distortion, check_intrinsics
from mvoformer.runtime.errors import InputError


class ResizePolicy(str, Enum):
    COVER = "cover"  # scale up or down so the target is covered, then centre-crop
    OFFICIAL = "official"  # upscale only when smaller (the official CropCenter)


@dataclass(frozen=True)
class CropTransform:
    """The resize + centre crop from a source size to the model's input size."""

    src_size: tuple[int, int]  # (height, width)
    dst_size: tuple[int, int]  # (height, width)
    scale: float
    resized: tuple[int, int]  # (height, width) after the resize
    offset: tuple[int, int]  # (y1, x1) of the crop in the resized image

    @classmethod
    def fit(cls, src: tuple[int, int], dst: tuple[int, int], policy: ResizePolicy) -> CropTransform:
        h, w = src
        th, tw = dst
        s = max(th / h, tw / w)
        if ResizePolicy(policy) is ResizePolicy.OFFICIAL:
            s = max(1.0, s)
        rh, rw = (int(round(h * s)), int(round(w * s))) if s != 1.0 else (h, w)
        # The official crop offsets truncate towards zero.
        return cls(src, dst, s, (rh, rw), (int((rh - th) / 2), int((rw - tw) / 2)))

    def apply(self, image: np.ndarray) -> np.ndarray:
        """(H, W, C) float32 -> (th, tw, C) float32."""
        if self.resized != self.src_size:
            interp = cv2.INTER_LINEAR if self.scale > 1.0 else cv2.INTER_AREA
            image = cv2.resize(image, (self.resized[1], self.resized[0]), interpolation=interp)
        y1, x1 = self.offset
        th, tw = self.dst_size
        return image[y1:y1 + th, x1:x1 + tw]

    def intrinsics(self, k: Intrinsics) -> Intrinsics:
        """The official transform (the network's input convention, for parity): the principal point scaled."""
        s = self.scale
        return Intrinsics(k.fx * s, k.fy * s, k.cx * s - self.offset[1], k.cy * s - self.offset[0])

    def pixel_intrinsics(self, k: Intrinsics) -> Intrinsics:
        """``k`` (OpenCV's pixel-centre convention, as datasets and --intrinsics give it) for the output's
        pixels in the same convention: cv2.resize to (rh, rw) puts source pixel centre x at (x + 0.5) sx - 0.5
        with sx = rw / w (the rounded size's own factor, per axis), so the principal point moves about
        0.5 (s - 1) px from the official transform's (-0.18 px at KITTI's 0.65, -0.39 px for 1080p at 0.22).
        What geometry on the output's pixels (the back end) needs."""
        (h, w), (rh, rw) = self.src_size, self.resized
        sx, sy = rw / w, rh / h
        return Intrinsics(k.fx * sx, k.fy * sy, (k.cx + 0.5) * sx - 0.5 - self.offset[1],
                          (k.cy + 0.5) * sy - 0.5 - self.offset[0])


def intrinsics_layer(height: int, width: int, k: Intrinsics) -> np.ndarray:
    """The official intrinsics layer (2, H, W) float32: ((u - cx + 0.5)/fx, (v - cy + 0.5)/fy)."""
    u = (np.arange(width, dtype=np.float32) - np.float32(k.cx) + np.float32(0.5)) / np.float32(k.fx)
    v = (np.arange(height, dtype=np.float32) - np.float32(k.cy) + np.float32(0.5)) / np.float32(k.fy)
    return np.stack([np.broadcast_to(u[None, :], (height, width)),
                     np.broadcast_to(v[:, None], (height, width))]).astype(np.float32)


class Undistorter:
    """Lens undistortion with OpenCV (radial-tangential k1, k2, p1, p2[, k3], or the rational model's 8),
    keeping the camera matrix, so the intrinsics given for the distorted camera hold for the undistorted image."""

    def __init__(self, k: Intrinsics, distortion: tuple[float, ...], size: tuple[int, int]):
        check_distortion(tuple(distortion), "distortion")
        h, w = size
        self.maps = cv2.initUndistortRectifyMap(
            k.matrix(), np.asarray(distortion, dtype=np.float64), None, k.matrix(), (w, h), cv2.CV_32FC1)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        return cv2.remap(image, self.maps[0], self.maps[1], interpolation=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT)


def to_rgb_float(frame: np.ndarray, bgr: bool = True) -> np.ndarray:
    """A decoded frame (H, W), (H, W, 1), (H, W, 3) or (H, W, 4), uint8 or uint16 -> (H, W, 3) float32
    RGB in [0, 255]. Grey becomes three equal channels."""
    if frame.ndim == 3 and frame.shape[2] == 1:
        frame = frame[:, :, 0]
    if frame.dtype == np.uint16:  # 16-bit PNGs: keep the [0, 255] range the network was trained on
        frame = (frame.astype(np.float32) / 257.0)
    elif frame.dtype != np.uint8 and frame.dtype != np.float32:
        raise InputError(f"frames must be 8- or 16-bit images, got dtype {frame.dtype}")
    frame = frame.astype(np.float32, copy=False)
    if frame.ndim == 2:
        return np.repeat(frame[:, :, None], 3, axis=2)
    if frame.shape[2] == 4:
        frame = frame[:, :, :3]
    if frame.shape[2] != 3:
        raise InputError(f"frames must have 1, 3 or 4 channels, got {frame.shape[2]}")
    # cvtColor swaps the channels exactly, ~8x faster than copying the reversed-stride view frame[:, :, ::-1]
    return cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_BGR2RGB) if bgr else frame


def to_image_u8(image: np.ndarray) -> np.ndarray:
    """A preprocessed frame (1, 3, H, W) float RGB in [0, 255] -> (H, W, 3) uint8 RGB, for showing it."""
    return np.clip(image.reshape(3, *image.shape[-2:]).transpose(1, 2, 0), 0, 255).astype(np.uint8)


class Preprocessor:
    """Raw frames of one size -> the model's (1, 3, H, W) RGB [0, 255] input, plus the intrinsics layer.

    Built once per stream: the undistortion maps, crop and intrinsics layer are computed in the
    constructor, so per frame there is only remap (if distorted), resize and crop.
    """

    def __init__(self, src_size: tuple[int, int], dst_size: tuple[int, int], intrinsics: Intrinsics,
                 distortion: tuple[float, ...] | None = None, policy: ResizePolicy = ResizePolicy.COVER):
        h, w = src_size
        self.src_size = src_size
        check_intrinsics(intrinsics, w, h)
        self.undistort = Undistorter(intrinsics, distortion, src_size) if distortion else None
        self.crop = CropTransform.fit(src_size, dst_size, policy)
        self.intrinsics = self.crop.intrinsics(intrinsics)
        self.pixel_intrinsics = self.crop.pixel_intrinsics(intrinsics)
        self.layer = intrinsics_layer(dst_size[0], dst_size[1], self.intrinsics)[None]  # (1, 2, H, W)

    def __call__(self, frame: np.ndarray, bgr: bool = True) -> np.ndarray:
        """(h, w[, c]) decoded frame -> (1, 3, H, W) float32 RGB in [0, 255]."""
        if frame.shape[:2] != self.src_size:
            raise InputError(
                f"frame size changed mid-stream: {frame.shape[1]}x{frame.shape[0]}, "
                f"the stream started at {self.src_size[1]}x{self.src_size[0]}")
        rgb = to_rgb_float(frame, bgr)
        if self.undistort is not None:
            rgb = self.undistort(rgb)
        rgb = self.crop.apply(rgb)
        return np.ascontiguousarray(rgb.transpose(2, 0, 1)[None])  # (1, 3, H, W)
