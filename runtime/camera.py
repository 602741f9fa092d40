"""The camera: pinhole intrinsics, read from ``--intrinsics`` text or a calibration file, and their one check.

Reading checks the text (how many numbers, no empty item, numbers at all, finite) and distortion
coefficients against what lenses have (`check_distortion`). What the intrinsics must satisfy is
`check_intrinsics`, made where the frame size is known: a run's plan calls it on the first decoded frame,
before any model work (`runtime.run.plan`), and the `Preprocessor` calls it for every other user of the
odometry. Intrinsics given with a dataset folder pass through the same check. Calibration files are read
by `runtime.calibration`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mvoformer.runtime.calibration import read_calibration, split_numbers, to_numbers
from mvoformer.runtime.errors import InputError

log = logging.getLogger("mvoformer")

# Bounds of what cameras have. A focal length of 0.05 x the longer side is a 169 degree field of view
# (beyond a pinhole model's use), 1000 x is 0.06 degrees (beyond a telescope's camera); 1e-300 or 1e30
# (a typo, or intrinsics in other units) would reach the network as an intrinsics layer of zeros or
# infinities, failing at the first pose or, worse, not at all.
MIN_FOCAL_PER_SIDE = 0.05
MAX_FOCAL_PER_SIDE = 1000.0
MAX_PIXEL_ASPECT = 4.0  # fy / fx; anamorphic lenses reach 2
CENTRE_TOLERANCE = 0.25  # a principal point further from the centre than this share of the side is warned of
# Distortion acts on normalised coordinates (|x| ~ 1 at the image border): real radial terms stay within
# a few units (wide-angle rational fits reach tens), tangential ones within hundredths.
MAX_RADIAL = 1000.0
MAX_TANGENTIAL = 1.0
DISTORTION_COUNTS = (4, 5, 8)
DISTORTION_LABELS = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")  # OpenCV's order


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels: focal lengths (fx, fy) and principal point (cx, cy)."""

    fx: float
    fy: float
    cx: float
    cy: float

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.fx, self.fy, self.cx, self.cy)

    def matrix(self) -> np.ndarray:
        """(3, 3) camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


def parse_numbers(text: str, name: str, counts: tuple[int, ...]) -> tuple[float, ...]:
    """'a,b,c' (or 'a b c') -> floats, with a one-line error naming ``name`` for a wrong count, an empty
    item, a non-number or a non-finite value."""
    items = split_numbers(text, name)
    want = " or ".join(str(c) for c in counts)
    if len(items) not in counts:
        raise InputError(f"{name} needs {want} comma-separated numbers, got {len(items)}: '{text}'")
    return to_numbers(items, name, text)


def parse_intrinsics(text: str | None, row: int | None = None, folder_camera: int | None = None
                     ) -> tuple[Intrinsics | None, tuple[float, ...] | None]:
    """'fx,fy,cx,cy', or a calibration file (`runtime.calibration`: DPVO / DROID-SLAM's one line, KITTI's
    calib.txt, its row ``row`` or the one of the image folder's ``folder_camera``) -> (Intrinsics, the file's
    distortion or None)."""
    if text is None:
        if row is not None:
            raise InputError("--calib-row needs a calibration file: --calib calib.txt")
        return None, None
    path = Path(text)
    if path.exists() and not path.is_file():
        raise InputError(f"calibration file {path} is not a regular file")
    if path.is_file():
        pinhole, distortion = read_calibration(path, row, folder_camera)
        if distortion is not None:
            check_distortion(distortion, f"the distortion of {path}")
        return Intrinsics(*pinhole), distortion
    if row is not None:
        raise InputError(f"--calib-row needs a calibration file; {text} is none")
    return Intrinsics(*parse_numbers(text, "--intrinsics", (4,))), None


def parse_distortion(text: str | None) -> tuple[float, ...] | None:
    """'k1,k2,p1,p2[,k3[,k4,k5,k6]]' -> floats (OpenCV's radial-tangential and rational coefficients)."""
    if text is None:
        return None
    values = parse_numbers(text, "--distortion", DISTORTION_COUNTS)
    check_distortion(values, "--distortion")
    return values


def check_distortion(values: tuple[float, ...], name: str) -> None:
    """Reject coefficients no lens has (a radial term beyond +-MAX_RADIAL, a tangential one beyond +-MAX_TANGENTIAL)."""
    if len(values) not in DISTORTION_COUNTS:
        raise InputError(f"{name}: {len(values)} coefficients, OpenCV takes 4, 5 or 8 (k1,k2,p1,p2[,k3[,k4,k5,k6]])")
    for label, v in zip(DISTORTION_LABELS, values):
        bound = MAX_TANGENTIAL if label.startswith("p") else MAX_RADIAL
        if abs(v) > bound:
            raise InputError(f"{name}: {label} = {v:g} is beyond any lens (|{label}| <= {bound:g} for "
                             "normalised image coordinates)")


def check_intrinsics(k: Intrinsics, width: int, height: int) -> None:
    """Reject intrinsics that cannot belong to a ``width x height`` image; warn about a principal point far
    from the image centre (intrinsics of another resolution or crop, most likely)."""
    if k.fx <= 0 or k.fy <= 0:
        raise InputError(f"intrinsics: focal lengths must be positive, got fx={k.fx:g}, fy={k.fy:g}")
    if not (0 <= k.cx <= width and 0 <= k.cy <= height):
        raise InputError(
            f"intrinsics: principal point ({k.cx:g}, {k.cy:g}) lies outside the {width}x{height} image")
    side = max(width, height)
    for name, f in (("fx", k.fx), ("fy", k.fy)):
        if not MIN_FOCAL_PER_SIDE * side <= f <= MAX_FOCAL_PER_SIDE * side:
            fov = math.degrees(2 * math.atan(side / (2 * f)))
            raise InputError(f"intrinsics: {name}={f:g} pixels gives a {width}x{height} image a {fov:.3g} degree "
                             f"field of view; no pinhole camera has it (focal lengths between "
                             f"{MIN_FOCAL_PER_SIDE:g} and {MAX_FOCAL_PER_SIDE:g} times the longer side, in pixels)")
    if not 1 / MAX_PIXEL_ASPECT <= k.fy / k.fx <= MAX_PIXEL_ASPECT:
        raise InputError(f"intrinsics: fy / fx = {k.fy / k.fx:.3g}: pixels that far from square are no camera's "
                         f"(between 1/{MAX_PIXEL_ASPECT:g} and {MAX_PIXEL_ASPECT:g})")
    if abs(k.cx - width / 2) > CENTRE_TOLERANCE * width or abs(k.cy - height / 2) > CENTRE_TOLERANCE * height:
        log.warning("intrinsics: the principal point (%g, %g) is far from the centre (%g, %g) of the %dx%d "
                    "frames: are they for another image size or crop?", k.cx, k.cy, width / 2, height / 2,
                    width, height)
