"""What one odometry run writes besides the trajectory: its default name, and the raw motions.

The paths are checked before any work by `runtime.output_paths` (writable, distinct, never a file the run
reads); files are opened only once the input and the model are known good, so a run refused at start
leaves an earlier result in place.
"""

from __future__ import annotations

import glob as globlib
from pathlib import Path
from typing import Iterable

import numpy as np

from mvoformer.runtime.contract import MOTION_FRAME
from mvoformer.runtime.line_writer import LineWriter, comment_lines

TRAJECTORY_SUFFIX = "_traj.txt"
# Folder names that say which camera or stream, not which sequence (KITTI, TUM RGB-D, EuRoC, TartanAir
# and common habits): a default name made of them alone would be the same for every sequence.
GENERIC_FOLDERS = frozenset({"image_0", "image_1", "image_2", "image_3", "image_left", "image_right", "rgb",
                             "depth", "cam0", "cam1", "data", "mav0", "images", "image", "imgs", "img", "frames"})


def sequence_name(folder: Path) -> str:
    """The folder's name, prefixed by its parents' names while the names are generic ones
    (``kitti/00/image_2`` -> ``00_image_2``, ``V1_01/mav0/cam0/data`` -> ``V1_01_mav0_cam0_data``)."""
    parts = folder.resolve().parts[1:]  # without the root
    names: list[str] = []
    for part in reversed(parts):
        names.insert(0, part)
        if part.lower() not in GENERIC_FOLDERS:
            break
    return "_".join(names)


def default_output(source: str) -> Path:
    """``<name>_traj.txt`` in the current folder (a relative path), ``<name>`` being the video's stem, or the
    sequence name (`sequence_name`) of the image or dataset folder or of the folder a glob's pattern starts
    in (``seq/*.png`` -> ``seq``). Inputs often live in read-only dataset folders, so the default is never
    beside them."""
    path = Path(source)
    if globlib.has_magic(source):
        fixed = next((i for i, p in enumerate(path.parts) if globlib.has_magic(p)), len(path.parts))
        name = sequence_name(Path(*path.parts[:fixed]) if fixed else Path.cwd())
    elif path.is_dir():
        name = sequence_name(path)
    else:
        name = path.stem
    return Path(f"{name or 'trajectory'}{TRAJECTORY_SUFFIX}")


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
