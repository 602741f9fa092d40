"""KITTI odometry: ``image_2/`` (or ``image_0/``), ``calib.txt``, ``times.txt``, optional ``poses.txt``.

``calib.txt`` rows are 3x4 projection matrices, labelled ``P0:`` .. ``P3:`` in the official files (some
copies drop the labels): fx = P[0], cx = P[2], fy = P[5], cy = P[6]. ``image_2`` uses P2 and ``image_0``
P0, falling back to the first row when a copy has fewer rows (the rectified cameras share fx, cx, cy).
Ground truth (3x4 camera-to-world per frame) comes from ``poses.txt`` in the sequence folder or a
given file (``dataset/poses/NN.txt`` in the official layout) and is stamped with ``times.txt``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mvoformer.runtime.calibration import pinhole_of_projection, projection_rows
from mvoformer.runtime.datasets.sequence import (DatasetError, DatasetKind, DatasetSequence, image_size,
                                                list_images, read_lines, require, stamp_by_index)
from mvoformer.runtime.trajectory import Convention, read_kitti

KITTI_RATE_HZ = 10.0  # used only where times.txt is absent


def read_calib(path: Path, camera: int) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) of camera ``camera`` (0..3) from a KITTI ``calib.txt`` (its first row where it has
    fewer rows)."""
    rows = projection_rows(require(path, "KITTI calibration"))
    return pinhole_of_projection(rows.get(camera, rows[min(rows)]))


def read_times(path: Path, count: int) -> np.ndarray:
    """(count,) seconds from ``times.txt``, or 10 Hz where the file is absent."""
    if not path.exists():
        return np.arange(count, dtype=np.float64) / KITTI_RATE_HZ
    try:
        stamps = np.array([float(t[0]) for _, t in read_lines(path)], dtype=np.float64)
    except ValueError:
        raise DatasetError(f"{path}: timestamps must be numbers") from None
    if stamps.shape[0] != count:
        raise DatasetError(f"{path}: {stamps.shape[0]} timestamps for {count} frames")
    return stamps


def read_kitti_sequence(root: Path, gt: Path | None = None) -> DatasetSequence:
    for folder, camera in (("image_2", 2), ("image_0", 0)):
        if (root / folder).is_dir():
            break
    else:
        raise DatasetError(f"{root / 'image_2'}: missing (KITTI frames: image_2/ or image_0/)")
    frames = list_images(root / folder, "KITTI frames")
    intrinsics = read_calib(root / "calib.txt", camera)
    stamps = read_times(root / "times.txt", len(frames))
    gt_path = gt if gt is not None else (root / "poses.txt" if (root / "poses.txt").exists() else None)
    ground_truth = None
    if gt_path is not None:
        poses = read_kitti(require(Path(gt_path), "KITTI ground-truth poses"), Convention.CAMERA.value)
        ground_truth = stamp_by_index(poses, stamps, gt_path)
    return DatasetSequence(name=root.name, kind=DatasetKind.KITTI, root=root, frames=tuple(frames),
                           timestamps=stamps, intrinsics=intrinsics, image_size=image_size(frames[0]),
                           distortion=None, ground_truth=ground_truth,
                           sources=(root / "calib.txt", root / "times.txt") + ((Path(gt_path),) if gt_path else ()))
