"""The common description of a recorded sequence: frames, timestamps, calibration, ground truth."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import cv2
import numpy as np

from mvoformer.runtime.frames import IMAGE_SUFFIXES
from mvoformer.runtime.trajectory import Trajectory


class DatasetError(ValueError):
    """A dataset folder that cannot be read; the message is one line naming the missing/bad file."""


class DatasetKind(str, Enum):
    KITTI = "kitti"
    TUM = "tum"
    TARTANAIR = "tartanair"
    EUROC = "euroc"


@dataclass(frozen=True, eq=False)
class DatasetSequence:
    """One sequence of a public dataset, ready for the runtime.

    frames: N image paths in time order; timestamps: (N,) float64 seconds (the frame index where the
    dataset has none: TartanAir); intrinsics: (fx, fy, cx, cy) in pixels of the stored images;
    distortion: OpenCV (k1, k2, p1, p2[, k3]) or None for undistorted images; image_size: (height, width);
    ground_truth: camera-to-world poses on the frames' clock, or None; its ``convention`` names the axes
    (``camera`` for KITTI, TUM and EuRoC with T_BS applied, ``ned`` for TartanAir); sources: the other
    files read (frame lists, calibration, timestamps, ground truth), which no output may replace.
    """

    name: str
    kind: DatasetKind
    root: Path
    frames: tuple[Path, ...]
    timestamps: np.ndarray
    intrinsics: tuple[float, float, float, float]
    image_size: tuple[int, int]
    distortion: tuple[float, ...] | None = None
    ground_truth: Trajectory | None = None
    sources: tuple[Path, ...] = ()

    def __post_init__(self) -> None:
        stamps = np.array(self.timestamps, dtype=np.float64).reshape(-1)
        if stamps.shape[0] != len(self.frames):
            raise DatasetError(f"{self.root}: {len(self.frames)} frames but {stamps.shape[0]} timestamps")
        stamps.setflags(write=False)
        object.__setattr__(self, "timestamps", stamps)
        object.__setattr__(self, "frames", tuple(Path(f) for f in self.frames))
        object.__setattr__(self, "sources", tuple(Path(f) for f in self.sources if Path(f).exists()))
        object.__setattr__(self, "intrinsics", tuple(float(v) for v in self.intrinsics))
        if self.distortion is not None:
            object.__setattr__(self, "distortion", tuple(float(v) for v in self.distortion))

    def __len__(self) -> int:
        return len(self.frames)


def stamp_by_index(gt: Trajectory, stamps: np.ndarray, where: Path) -> Trajectory:
    """A ground truth of one pose per frame without timestamps (KITTI poses, TartanAir ``pose_left.txt``)
    stamped with the (N,) frame ``stamps``; a DatasetError naming ``where`` when the counts differ."""
    if len(gt) != len(stamps):
        raise DatasetError(f"{where}: {len(gt)} poses for {len(stamps)} frames")
    return Trajectory(gt.poses, stamps, gt.convention)


def require(path: Path, what: str) -> Path:
    """``path`` if it exists, else a DatasetError naming it."""
    if not path.exists():
        raise DatasetError(f"{path}: missing ({what})")
    return path


def list_images(folder: Path, what: str) -> list[Path]:
    """Image files of ``folder`` sorted by name; an error if there are none."""
    require(folder, what)
    frames = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
    if not frames:
        raise DatasetError(f"{folder}: no images ({what})")
    return frames


def image_size(path: Path) -> tuple[int, int]:
    """(height, width) of one image file."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DatasetError(f"{path}: cannot read the image")
    return int(img.shape[0]), int(img.shape[1])


def read_lines(path: Path) -> list[tuple[int, list[str]]]:
    """Non-empty, non-``#`` lines as (line number, whitespace tokens)."""
    out = []
    for number, line in enumerate(path.read_text(encoding="utf-8-sig").splitlines(), 1):
        s = line.strip()
        if s and not s.startswith("#"):
            out.append((number, s.replace(",", " ").split()))
    return out
