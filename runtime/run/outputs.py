"""What one odometry run writes, checked before any work: the trajectory, the raw motions, the plot.

Every path is tried for writing up front (a missing folder, a folder in the way, a read-only place, a
plot name OpenCV cannot encode, two outputs on one file, an output on the input) so a run never ends
in an error after the work is done. Files are opened only once the input and the model are known good,
so a run refused at start leaves an earlier result in place.
"""

from __future__ import annotations

import glob as globlib
import os
from pathlib import Path
from typing import Iterable

import cv2
import numpy as np

from mvoformer.runtime.contract import MOTION_FRAME
from mvoformer.runtime.errors import InputError
from mvoformer.runtime.line_writer import LineWriter, comment_lines

TRAJECTORY_SUFFIX = "_traj.txt"


def default_output(source: str) -> Path:
    """``<name>_traj.txt`` in the current folder (a relative path), ``<name>`` being the video's stem, the
    image or dataset folder's name, or for a glob the folder its pattern starts in (``seq/*.png`` -> ``seq``).
    Inputs often live in read-only dataset folders, so the default is never beside them."""
    path = Path(source)
    if globlib.has_magic(source):
        fixed = next((i for i, p in enumerate(path.parts) if globlib.has_magic(p)), len(path.parts))
        name = Path(*path.parts[:fixed]).resolve().name if fixed else Path.cwd().name
    elif path.is_dir():
        name = path.resolve().name
    else:
        name = path.stem
    return Path(f"{name or 'trajectory'}{TRAJECTORY_SUFFIX}")


def check_writable(path: Path, what: str) -> None:
    """An `InputError` naming ``what`` unless ``path`` can be created (or appended to) now; a file made by
    the check is removed again, an existing one is left untouched."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{what} {path} is a folder, not a file name")
    if not path.parent.is_dir():
        raise InputError(f"{what} {path}: the folder {path.parent} does not exist")
    existed = path.exists()
    try:
        with open(path, "a", encoding="utf-8"):
            pass
    except OSError as e:
        raise InputError(f"{what} {path} is not writable ({e.strerror or e})") from None
    if not existed:
        path.unlink()


def check_outputs(outputs: dict[str, Path | None], input_path: str | None = None) -> None:
    """Check every given output path (``{"--output": path, "--plot": path, ...}``): writable, distinct,
    not the input, and the plot's name an image format OpenCV writes."""
    given = {what: Path(p) for what, p in outputs.items() if p is not None}
    seen: dict[Path, str] = {}
    for what, path in given.items():
        key = Path(os.path.abspath(path))
        if key in seen:
            raise InputError(f"{seen[key]} and {what} are the same file {path}")
        seen[key] = what
        if input_path is not None and os.path.isfile(input_path) and path.exists() \
                and os.path.samefile(input_path, path):
            raise InputError(f"{what} {path} is the input file")
    plot = given.get("--plot")
    if plot is not None and not cv2.haveImageWriter(str(plot)):
        raise InputError(f"--plot {plot}: OpenCV cannot write this image type (name it .png)")
    for what, path in given.items():
        check_writable(path, what)


class MotionWriter(LineWriter):
    """The raw network motions, one line per frame pair ``tx ty tz rx ry rz``, flushed per line.

    Each line is the motion of frame t in frame t-1 as the motion source gives it (the pose network's output,
    already times pose_std, NED camera frame, before any scale mode and any back end); line k belongs to the
    pair of trajectory poses k and k+1.
    """

    def __init__(self, path: str | Path, header: Iterable[str] = ()):
        super().__init__(path, comment_lines([
            *header, "tx ty tz rx ry rz: translation and rotation vector of frame t in frame t-1",
            f"{MOTION_FRAME}; raw network output times pose_std, before the scale mode"]))

    def write(self, motion: np.ndarray) -> None:
        m = np.asarray(motion, dtype=np.float64).reshape(-1)
        if m.shape != (6,):
            raise ValueError(f"{self.path}: a motion has 6 values, got {m.size}")
        self.write_line(" ".join(f"{v:.9e}" for v in m))


def read_motions(path: str | Path) -> np.ndarray:
    """(N, 6) motions of a file written by `MotionWriter`."""
    rows = [line.split() for line in Path(path).read_text().splitlines() if line.strip() and not line.startswith("#")]
    return np.array(rows, dtype=np.float64).reshape(-1, 6)
