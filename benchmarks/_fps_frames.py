"""The frames both sides of benchmarks/fps.py see: a real clip (KITTI) or the synthetic generator.

numpy + OpenCV only: the ORT memory probe (a child process without torch) reads frames through it too.
Frames stay as decoded (KITTI grey PNGs: (h, w) uint8; synthetic: (H, W, 3) uint8 RGB); each side turns
them into the model input with the same ``Preprocessor`` (resize + centre crop to the model size).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from benchmarks._common import SHARED_DATA

SHARED_KITTI = SHARED_DATA / "kitti_seq1"
SYNTHETIC = "synthetic"


class FramesError(ValueError):
    """Not enough frames, or a source that cannot be read; one line."""


@dataclass(frozen=True)
class Clip:
    name: str  # what the record calls it, e.g. "kitti_seq1 (KITTI, 1226x370 grey)"
    frames: tuple[np.ndarray, ...]  # decoded frames, all of one size
    intrinsics: tuple[float, float, float, float]  # (fx, fy, cx, cy) of the decoded frames
    bgr: bool  # channel order of 3-channel frames (cv2 decodes BGR; the generator renders RGB)

    def save(self, path: Path, count: int) -> None:
        """The first ``count`` frames into an ``.npz`` for a child process (``load_saved``)."""
        np.savez(path, frames=np.stack(self.frames[:count]), intrinsics=np.asarray(self.intrinsics),
                 bgr=np.asarray(self.bgr), name=np.asarray(self.name))


def load_saved(path: str | Path) -> Clip:
    data = np.load(path)
    return Clip(str(data["name"]), tuple(data["frames"]), tuple(float(v) for v in data["intrinsics"]),
                bool(data["bgr"]))


def default_source() -> str:
    """The shared KITTI clip beside the checkout if present, else the synthetic generator."""
    return str(SHARED_KITTI) if SHARED_KITTI.is_dir() else SYNTHETIC


def load_clip(source: str, count: int, size: tuple[int, int], seed: int = 0) -> Clip:
    """``count`` consecutive frames from ``source``: a dataset folder (KITTI, TUM, EuRoC, TartanAir layouts)
    or ``synthetic`` (a driving sequence rendered at ``size`` = (height, width))."""
    if source == SYNTHETIC:
        return _synthetic(count, size, seed)
    from mvoformer.runtime.datasets import DatasetError, read_dataset

    try:
        seq = read_dataset(source)
    except DatasetError as error:
        raise FramesError(f"--frames {source}: {error}") from None
    if seq.distortion is not None:
        raise FramesError(f"--frames {source}: distorted frames ({seq.kind.value}); use an undistorted clip")
    if len(seq) < count:
        raise FramesError(f"--frames {source} has {len(seq)} frames, the run needs {count} "
                          f"(--pairs + --warmup + 1); use --frames {SYNTHETIC} or fewer pairs")
    frames = []
    for path in seq.frames[:count]:
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise FramesError(f"--frames {source}: {path.name} does not decode as an image")
        frames.append(image)
    h, w = frames[0].shape[:2]
    kind = "grey" if frames[0].ndim == 2 else "colour"
    return Clip(f"{seq.name} ({seq.kind.value.upper()}, {w}x{h} {kind})", tuple(frames), seq.intrinsics, True)


def _synthetic(count: int, size: tuple[int, int], seed: int) -> Clip:
    from mvoformer.models.synthetic.camera import MotionKind
    from mvoformer.models.synthetic.sequence import SequenceSpec, iter_frames, plan_sequence

    if count < 2:
        raise FramesError(f"the run needs at least 2 frames, got {count}")
    plan = plan_sequence(SequenceSpec(MotionKind.DRIVING, count, size[0], size[1], seed))
    k = plan.camera.intrinsics
    frames = tuple(f.image for f in iter_frames(plan))  # (H, W, 3) uint8 RGB
    return Clip(f"synthetic driving (seed {seed}, {size[1]}x{size[0]} RGB)", frames, (k.fx, k.fy, k.cx, k.cy), False)
