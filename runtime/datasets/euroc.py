"""EuRoC MAV: ``mav0/cam0/data.csv`` + ``data/``, ``sensor.yaml``, ground truth in the body frame.

``sensor.yaml`` gives ``intrinsics: [fu, fv, cu, cv]``, ``distortion_model: radial-tangential`` with
``distortion_coefficients: [k1, k2, p1, p2]``, ``resolution: [w, h]`` and ``T_BS`` (camera to body).
The ground truth (``mav0/state_groundtruth_estimate0/data.csv``, or a TUM file such as
``groundtruth_body_tum.txt`` beside ``mav0``, or a given file) is the IMU body pose T_WB; the camera
pose is ``T_WC = T_WB T_BS``. The yaml is read with a few patterns (no yaml package at runtime).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from mvoformer.runtime.datasets.sequence import (DatasetError, DatasetKind, DatasetSequence, image_size, read_lines,
                                                require)
from mvoformer.runtime.trajectory import Convention, Trajectory, read_trajectory


def _yaml_list(text: str, key: str, path: Path, count: int | None = None, after: str = "") -> list[float] | None:
    start = text.find(after) if after else 0
    if start < 0:
        return None
    m = re.compile(rf"^\s*{key}\s*:\s*\[([^\]]*)\]", re.MULTILINE | re.DOTALL).search(text, start)
    if m is None:
        return None
    try:
        values = [float(v) for v in m.group(1).replace("\n", " ").split(",") if v.strip()]
    except ValueError:
        raise DatasetError(f"{path}: '{key}' must be a list of numbers") from None
    if count is not None and len(values) != count:
        raise DatasetError(f"{path}: '{key}' needs {count} numbers, got {len(values)}")
    return values


def read_sensor_yaml(path: Path) -> dict:
    """{intrinsics, distortion or None, image_size (h, w) or None, T_BS (4, 4) or None}."""
    lines = require(path, "EuRoC camera calibration").read_text().splitlines()
    text = "\n".join(line.split("#", 1)[0] for line in lines)  # comments off
    intrinsics = _yaml_list(text, "intrinsics", path, 4)
    if intrinsics is None:
        raise DatasetError(f"{path}: no 'intrinsics: [fu, fv, cu, cv]'")
    model = re.search(r"^\s*distortion_model\s*:\s*(\S+)", text, re.MULTILINE)
    coeffs = _yaml_list(text, "distortion_coefficients", path)
    if model and model.group(1) not in ("radial-tangential", "radtan", "plumb_bob") and coeffs and any(coeffs):
        raise DatasetError(f"{path}: distortion model '{model.group(1)}' is not supported (radial-tangential only)")
    if coeffs is not None and len(coeffs) not in (4, 5):
        raise DatasetError(f"{path}: 'distortion_coefficients' needs 4 or 5 numbers, got {len(coeffs)}")
    resolution = _yaml_list(text, "resolution", path, 2)
    t_bs = _yaml_list(text, "data", path, 16, after="T_BS")
    return {
        "intrinsics": tuple(intrinsics),
        "distortion": tuple(coeffs) if coeffs and any(coeffs) else None,
        "image_size": (int(resolution[1]), int(resolution[0])) if resolution else None,
        "T_BS": np.array(t_bs).reshape(4, 4) if t_bs else None,
    }


def _find_gt(seq_root: Path, mav0: Path) -> Path | None:
    csv = mav0 / "state_groundtruth_estimate0" / "data.csv"
    if csv.exists():
        return csv
    candidates = sorted(seq_root.glob("*groundtruth*.txt")) + sorted(seq_root.glob("*groundtruth*.csv"))
    return candidates[0] if candidates else None


def read_euroc_sequence(root: Path, gt: Path | None = None) -> DatasetSequence:
    if (root / "mav0").is_dir():
        mav0, seq_root = root / "mav0", root
    elif root.name == "mav0":
        mav0, seq_root = root, root.parent
    else:
        raise DatasetError(f"{root / 'mav0'}: missing (EuRoC layout: mav0/cam0/data.csv)")
    cam = mav0 / "cam0"
    listing = require(cam / "data.csv", "EuRoC frame list")
    stamps, frames = [], []
    for number, tokens in read_lines(listing):
        if len(tokens) < 2:
            raise DatasetError(f"{listing}:{number}: needs 'timestamp [ns],filename'")
        try:
            stamps.append(int(tokens[0]) * 1e-9)
        except ValueError:
            raise DatasetError(f"{listing}:{number}: '{tokens[0]}' is not a timestamp in ns") from None
        frames.append(cam / "data" / tokens[1])
    if not frames:
        raise DatasetError(f"{listing}: no frames listed")
    for frame in frames:
        require(frame, f"frame listed in {listing.name}")
    calib = read_sensor_yaml(cam / "sensor.yaml")
    size = calib["image_size"] or image_size(frames[0])
    gt_path = Path(gt) if gt is not None else _find_gt(seq_root, mav0)
    ground_truth = None
    if gt_path is not None:
        body = read_trajectory(require(gt_path, "EuRoC ground truth"), convention=Convention.BODY.value)
        if body.timestamps is None:
            raise DatasetError(f"{gt_path}: EuRoC ground truth needs timestamps (TUM or EuRoC csv)")
        if calib["T_BS"] is None:  # no extrinsic: the body poses are all there is
            ground_truth = body
        else:
            ground_truth = Trajectory(body.poses @ calib["T_BS"][None], body.timestamps, Convention.CAMERA.value)
    return DatasetSequence(name=seq_root.name, kind=DatasetKind.EUROC, root=root, frames=tuple(frames),
                           timestamps=np.array(stamps), intrinsics=calib["intrinsics"], image_size=size,
                           distortion=calib["distortion"], ground_truth=ground_truth,
                           sources=(listing, cam / "sensor.yaml") + ((gt_path,) if gt_path else ()))
