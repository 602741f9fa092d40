"""TartanAir: ``image_left/*.png`` and ``pose_left.txt`` (NED, one pose per frame), fixed intrinsics.

TartanAir has no timestamps: the frame index stands in for seconds, on the frames and the ground
truth alike, so that a trajectory written with those stamps associates frame by frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mvoformer.runtime.datasets.sequence import DatasetKind, DatasetSequence, image_size, list_images, stamp_by_index
from mvoformer.runtime.trajectory import Convention, read_tartanair

TARTANAIR_INTRINSICS = (320.0, 320.0, 320.0, 240.0)  # 640 x 480 pinhole


def read_tartanair_sequence(root: Path, gt: Path | None = None) -> DatasetSequence:
    frames = list_images(root / "image_left", "TartanAir frames")
    stamps = np.arange(len(frames), dtype=np.float64)
    gt_path = Path(gt) if gt is not None else root / "pose_left.txt"
    ground_truth = None
    if gt is not None or gt_path.exists():
        ground_truth = stamp_by_index(read_tartanair(gt_path, Convention.NED.value), stamps, gt_path)
    return DatasetSequence(name=root.name, kind=DatasetKind.TARTANAIR, root=root, frames=tuple(frames),
                           timestamps=stamps, intrinsics=TARTANAIR_INTRINSICS, image_size=image_size(frames[0]),
                           distortion=None, ground_truth=ground_truth, sources=(gt_path,))
