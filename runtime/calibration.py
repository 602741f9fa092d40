"""Calibration files as the field writes them, read into pinhole intrinsics and lens distortion.

- One line ``fx fy cx cy [k1 k2 p1 p2 [k3 [k4 k5 k6]]]``: DPVO's and DROID-SLAM's ``calib/*.txt`` (4, 8,
  9 or 12 numbers; the first line that is not a ``#`` comment). The coefficients are OpenCV's, as
  DROID-SLAM hands them to ``cv2.undistort``.
- KITTI's ``calib.txt``: 3x4 projection rows ``P0: ...`` .. ``P3: ...`` (copies without the labels hold
  the same rows in order). ``fx = P[0]``, ``cx = P[2]``, ``fy = P[5]``, ``cy = P[6]``. The camera's row is
  ``row`` (``--calib-row``), else the one the image folder names (``image_2`` -> P2, the KITTI reader's
  choice), else any row when all rows share their intrinsics (KITTI odometry's rectified cameras do).

A 12-number line is a projection row when it has a projection's zeros and its 1 (``P[1] = P[4] = P[8] =
P[9] = 0``, ``P[10] = 1``); DROID's line has its fy there.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from mvoformer.runtime.errors import InputError

PROJECTION_SIZE = 12
LINE_COUNTS = (4, 8, 9, 12)  # fx fy cx cy + 0, 4, 5 or 8 OpenCV distortion coefficients
_LABEL = re.compile(r"^P(\d):$")
_CAMERA_FOLDER = re.compile(r"^image_(\d)$")  # KITTI's image_0 .. image_3


def split_numbers(text: str, name: str) -> list[str]:
    """The items of a list of numbers: comma-separated where it has commas, else whitespace-separated;
    an empty item (``364,,368``) is an error rather than skipped."""
    items = [p.strip() for p in text.split(",")] if "," in text else text.split()
    if any(not item for item in items):
        raise InputError(f"{name} has an empty item: '{text}'")
    return items


def to_numbers(items: list[str], name: str, text: str) -> tuple[float, ...]:
    """Finite floats, or an `InputError` naming ``name``."""
    try:
        values = tuple(float(item) for item in items)
    except ValueError:
        raise InputError(f"{name} must be numbers, got '{text}'") from None
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"{name} must be finite numbers, got '{text}'")
    return values


def _is_projection(values: tuple[float, ...]) -> bool:
    return (len(values) == PROJECTION_SIZE and values[1] == values[4] == values[8] == values[9] == 0
            and values[10] == 1)


def pinhole_of_projection(p: tuple[float, ...]) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) of a 3x4 row-major projection matrix."""
    return p[0], p[5], p[2], p[6]


def camera_of_folder(folder: str | Path) -> int | None:
    """The KITTI camera an image folder holds (``.../image_2`` -> 2), or None."""
    m = _CAMERA_FOLDER.match(Path(folder).name)
    return int(m.group(1)) if m else None


def projection_rows(path: Path) -> dict[int, tuple[float, ...]]:
    """{camera: 12 numbers} of a KITTI ``calib.txt`` (labelled ``P<n>:`` rows, or unlabelled rows in
    order); other labelled rows (``Tr:``, ``R0_rect:``) are skipped. An `InputError` naming the file."""
    rows: dict[int, tuple[float, ...]] = {}
    for number, line in enumerate(path.read_text(encoding="utf-8-sig", errors="replace").splitlines(), 1):
        tokens = line.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        label = _LABEL.match(tokens[0])
        if tokens[0].endswith(":") and label is None:
            continue
        values = tokens[1:] if label else tokens
        if len(values) != PROJECTION_SIZE:
            raise InputError(f"{path}:{number}: a projection row needs {PROJECTION_SIZE} numbers, got {len(values)}")
        rows[int(label.group(1)) if label else len(rows)] = to_numbers(values, f"{path}:{number}", line.strip())
    if not rows:
        raise InputError(f"{path}: no projection rows (P0: ... with {PROJECTION_SIZE} numbers)")
    return rows


def choose_row(rows: dict[int, tuple[float, ...]], path: Path, row: int | None, folder_camera: int | None
               ) -> tuple[float, float, float, float]:
    """The pinhole intrinsics of the camera's row (see the module docstring for the choice)."""
    if row is None:
        row = folder_camera if folder_camera in rows else None
    if row is not None:
        if row not in rows:
            raise InputError(f"--calib-row {row}: {path} has rows {', '.join(f'P{r}' for r in sorted(rows))}")
        return pinhole_of_projection(rows[row])
    pinholes = {pinhole_of_projection(p) for p in rows.values()}
    if len(pinholes) > 1:
        raise InputError(f"{path}: its projection rows differ in their intrinsics: name the camera's row "
                         f"with --calib-row ({', '.join(str(r) for r in sorted(rows))})")
    return pinholes.pop()


def read_calibration(path: Path, row: int | None = None, folder_camera: int | None = None
                     ) -> tuple[tuple[float, float, float, float], tuple[float, ...] | None]:
    """((fx, fy, cx, cy), distortion or None) of a calibration file in either format."""
    name = f"calibration file {path}"
    lines = [ln.strip() for ln in path.read_text(encoding="utf-8-sig", errors="replace").splitlines()]
    line = next((ln for ln in lines if ln and not ln.startswith("#")), "")
    first = line.split()[0] if line else ""
    if first.endswith(":") or _is_projection(to_numbers(split_numbers(line, name), name, line) if line else ()):
        return choose_row(projection_rows(path), path, row, folder_camera), None
    if row is not None:
        raise InputError(f"--calib-row {row} names a KITTI projection row, and {path} is a one-line calibration")
    values = to_numbers(split_numbers(line, name), name, line)
    if len(values) not in LINE_COUNTS:
        raise InputError(f"{name} needs {' or '.join(map(str, LINE_COUNTS))} numbers (fx fy cx cy [k1 k2 p1 p2 "
                         f"[k3 [k4 k5 k6]]]) or KITTI projection rows, got {len(values)}: '{line}'")
    return (values[0], values[1], values[2], values[3]), (tuple(values[4:]) or None)
