"""TUM RGB-D: ``rgb.txt`` (``timestamp rgb/<file>.png``), ``groundtruth.txt`` (TUM format).

Intrinsics and distortion of the Kinects are the dataset's published calibration, chosen by the
sequence name (``freiburg1`` / ``fr1`` ...; fr1 where the name says nothing); fr3 images are
already undistorted. Ground truth is the colour camera's optical frame (camera convention).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from mvoformer.runtime.datasets.sequence import (DatasetError, DatasetKind, DatasetSequence, image_size,
                                                read_lines, require)
from mvoformer.runtime.trajectory import Convention, read_tum

# (fx, fy, cx, cy), (k1, k2, p1, p2, k3) of the RGB cameras (vision.in.tum.de, "file formats").
TUM_CAMERAS: dict[str, tuple[tuple[float, float, float, float], tuple[float, ...] | None]] = {
    "fr1": ((517.3, 516.5, 318.6, 255.3), (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)),
    "fr2": ((520.9, 521.0, 325.1, 249.7), (0.2312, -0.7849, -0.0033, -0.0001, 0.9172)),
    "fr3": ((535.4, 539.2, 320.1, 247.6), None),
}
_NAME = re.compile(r"(?:freiburg|fr)([123])", re.IGNORECASE)


def camera_from_name(name: str) -> str:
    """'rgbd_dataset_freiburg2_desk' -> 'fr2'; fr1 where the name names no camera."""
    m = _NAME.search(name)
    return f"fr{m.group(1)}" if m else "fr1"


def read_tum_sequence(root: Path, gt: Path | None = None, camera: str | None = None) -> DatasetSequence:
    listing = require(root / "rgb.txt", "TUM RGB-D frame list")
    stamps, frames = [], []
    for number, tokens in read_lines(listing):
        if len(tokens) < 2:
            raise DatasetError(f"{listing}:{number}: needs 'timestamp filename'")
        try:
            stamps.append(float(tokens[0]))
        except ValueError:
            raise DatasetError(f"{listing}:{number}: '{tokens[0]}' is not a timestamp") from None
        frames.append(root / tokens[1])
    if not frames:
        raise DatasetError(f"{listing}: no frames listed")
    require(frames[0], f"first frame listed in {listing.name}")
    camera = camera or camera_from_name(root.name)
    if camera not in TUM_CAMERAS:
        raise DatasetError(f"unknown TUM camera '{camera}' (one of {', '.join(TUM_CAMERAS)})")
    intrinsics, distortion = TUM_CAMERAS[camera]
    gt_path = Path(gt) if gt is not None else root / "groundtruth.txt"
    ground_truth = read_tum(gt_path, Convention.CAMERA.value) if (gt is not None or gt_path.exists()) else None
    return DatasetSequence(name=root.name, kind=DatasetKind.TUM, root=root, frames=tuple(frames),
                           timestamps=np.array(stamps), intrinsics=intrinsics, image_size=image_size(frames[0]),
                           distortion=distortion, ground_truth=ground_truth, sources=(listing, gt_path))
