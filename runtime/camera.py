"""The camera: pinhole intrinsics, read from ``--intrinsics`` text or a calibration file, and their one check.

Reading only checks the text (how many numbers, numbers at all, finite). What the values must satisfy is
`check_intrinsics`, made where the frame size is known: a run's plan calls it on the first decoded frame,
before any model work (`runtime.run.plan`), and the `Preprocessor` calls it for every other user of the
odometry. Intrinsics given with a dataset folder pass through the same check.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mvoformer.runtime.errors import InputError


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
    """'a,b,c' -> floats, with a one-line error naming ``name`` for a wrong count or a non-number."""
    parts = [p for p in text.replace(" ", ",").split(",") if p]
    want = " or ".join(str(c) for c in counts)
    if len(parts) not in counts:
        raise InputError(f"{name} needs {want} comma-separated numbers, got {len(parts)}: '{text}'")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise InputError(f"{name} must be numbers, got '{text}'") from None
    if not all(np.isfinite(values)):
        raise InputError(f"{name} must be finite numbers, got '{text}'")
    return values


def parse_intrinsics(text: str | None) -> tuple[Intrinsics | None, tuple[float, ...] | None]:
    """'fx,fy,cx,cy', or a calibration file holding ``fx fy cx cy [k1 k2 p1 p2 [k3]]`` on its first line
    that is not a ``#`` comment (the DPVO / DROID-SLAM format) -> (Intrinsics, the file's distortion or None)."""
    if text is None:
        return None, None
    path = Path(text)
    if path.is_file():
        lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines()]
        line = next((ln for ln in lines if ln and not ln.startswith("#")), "")
        values = parse_numbers(line, f"--intrinsics file {path}", (4, 8, 9))
        return Intrinsics(*values[:4]), (tuple(values[4:]) or None)
    return Intrinsics(*parse_numbers(text, "--intrinsics", (4,))), None


def parse_distortion(text: str | None) -> tuple[float, ...] | None:
    """'k1,k2,p1,p2[,k3]' -> floats (OpenCV radial-tangential)."""
    return None if text is None else parse_numbers(text, "--distortion", (4, 5))


def check_intrinsics(k: Intrinsics, width: int, height: int) -> None:
    """Reject intrinsics that cannot belong to a ``width x height`` image."""
    if k.fx <= 0 or k.fy <= 0:
        raise InputError(f"intrinsics: focal lengths must be positive, got fx={k.fx:g}, fy={k.fy:g}")
    if not (0 <= k.cx <= width and 0 <= k.cy <= height):
        raise InputError(
            f"intrinsics: principal point ({k.cx:g}, {k.cy:g}) lies outside the {width}x{height} image")
