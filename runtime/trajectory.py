"""Trajectories and their file formats: TUM, KITTI, TartanAir and EuRoC ground truth.

A `Trajectory` is N camera-to-world poses (N, 4, 4) with optional timestamps (N,) in seconds; without
timestamps, poses are associated by index (KITTI, TartanAir). Its `convention` names the axes of the
pose frames: ``camera`` (x right, y down, z forward: KITTI, TUM RGB-D, our outputs), ``ned`` (x forward,
y right, z down: TartanAir, the MVOFormer network's motions), ``body`` (an IMU body frame: EuRoC ground
truth) or ``unknown``.

Formats (one pose per line, ``#`` lines are comments):
- TUM: ``timestamp tx ty tz qx qy qz qw``;
- KITTI: 12 numbers, the 3x4 row-major camera-to-world matrix, no timestamps;
- TartanAir ``pose_left.txt``: ``tx ty tz qx qy qz qw`` (NED), no timestamps;
- EuRoC ``state_groundtruth_estimate0/data.csv``: ``ns, px, py, pz, qw, qx, qy, qz, ...`` (read only).

Writers put the caller's header lines and a ``# convention: <name>`` line first (TUM, TartanAir; KITTI
files have no comment syntax that every reader accepts), so every output file says its convention.
Bad files raise `TrajectoryFormatError` with a one-line ``file:line: problem`` message.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from mvoformer.runtime import geometry as G
from mvoformer.runtime.line_writer import LineWriter, comment_lines


class TrajectoryFormatError(ValueError):
    """A trajectory file that cannot be read; the message is one line naming the file (and line)."""


class Convention(str, Enum):
    CAMERA = "camera"  # x right, y down, z forward
    NED = "ned"  # x forward, y right, z down (TartanAir)
    BODY = "body"  # an IMU body frame (EuRoC ground truth)
    UNKNOWN = "unknown"


class TrajectoryFormat(str, Enum):
    TUM = "tum"
    KITTI = "kitti"
    TARTANAIR = "tartanair"
    EUROC = "euroc"


# The formats `TrajectoryWriter` writes (EuRoC csv is read-only): the commands' --format choices.
OutputFormat = Enum("OutputFormat", {f.name: f.value for f in TrajectoryFormat if f is not TrajectoryFormat.EUROC},
                    type=str)


# A quaternion shorter than this cannot be normalised meaningfully (a zero row, a truncated file).
_MIN_QUAT_NORM = 1e-6
# KITTI rotation blocks are written with 6-9 digits; anything further from orthonormal is not a pose
# (a transposed or scaled matrix, columns in the wrong order).
_MAX_ORTHO_ERROR = 1e-2
# Beyond this no camera's position lies (7 astronomical units; ECEF and UTM coordinates stay below 1e8 m), and
# squared distances of larger values overflow the alignment and the metrics into inf and NaN (and hangs).
MAX_POSITION_M = 1e12
_CONVENTION_LINE = re.compile(r"^#\s*convention\s*:\s*(\w+)", re.IGNORECASE)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """N camera-to-world poses.

    poses: (N, 4, 4) float64; timestamps: (N,) float64 seconds, or None (associate by index);
    convention: a `Convention` value. Arrays are copied and made read-only.
    """

    poses: np.ndarray
    timestamps: np.ndarray | None = None
    convention: str = Convention.UNKNOWN.value

    def __post_init__(self) -> None:
        poses = np.array(self.poses, dtype=np.float64)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4) or poses.shape[0] == 0:
            raise TrajectoryFormatError(f"trajectory poses must have shape (N>=1, 4, 4), got {poses.shape}")
        if not np.all(np.isfinite(poses)):
            raise TrajectoryFormatError("trajectory poses contain non-finite values")
        reach = float(np.abs(poses[:, :3, 3]).max())
        if reach > MAX_POSITION_M:
            raise TrajectoryFormatError(f"trajectory positions reach {reach:.3g} m; no camera's do (at most "
                                        f"{MAX_POSITION_M:g} m)")
        poses.setflags(write=False)
        object.__setattr__(self, "poses", poses)
        if self.timestamps is not None:
            stamps = np.array(self.timestamps, dtype=np.float64).reshape(-1)
            if stamps.shape != (poses.shape[0],):
                raise TrajectoryFormatError(
                    f"trajectory has {poses.shape[0]} poses but {stamps.shape[0]} timestamps")
            if not np.all(np.isfinite(stamps)):
                raise TrajectoryFormatError("trajectory timestamps contain non-finite values")
            stamps.setflags(write=False)
            object.__setattr__(self, "timestamps", stamps)
        try:
            convention = Convention(str(getattr(self.convention, "value", self.convention)).lower()).value
        except ValueError:
            names = ", ".join(c.value for c in Convention)
            raise TrajectoryFormatError(f"unknown convention '{self.convention}' (one of {names})") from None
        object.__setattr__(self, "convention", convention)

    def __len__(self) -> int:
        return self.poses.shape[0]

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) camera centres in the world frame."""
        return self.poses[:, :3, 3]

    @property
    def quaternions(self) -> np.ndarray:
        """(N, 4) orientations (x, y, z, w), w >= 0."""
        return G.matrix_to_quat(self.poses[:, :3, :3])

    def subset(self, indices: Sequence[int] | np.ndarray) -> Trajectory:
        """The poses (and timestamps) at ``indices``, in that order (repeats allowed)."""
        idx = np.asarray(indices, dtype=np.int64)
        stamps = None if self.timestamps is None else self.timestamps[idx]
        return Trajectory(self.poses[idx], stamps, self.convention)

    def with_poses(self, poses: np.ndarray) -> Trajectory:
        """Same timestamps and convention, new (N, 4, 4) poses."""
        return Trajectory(poses, self.timestamps, self.convention)

    def to_convention(self, target: str) -> Trajectory:
        """Re-express camera <-> NED poses (world and body axes both change, as ``kitti2tartan``)."""
        target = Convention(target).value
        if target == self.convention:
            return self
        pair = (self.convention, target)
        if pair == (Convention.CAMERA.value, Convention.NED.value):
            return Trajectory(G.camera_to_ned(self.poses), self.timestamps, target)
        if pair == (Convention.NED.value, Convention.CAMERA.value):
            return Trajectory(G.ned_to_camera(self.poses), self.timestamps, target)
        raise TrajectoryFormatError(f"cannot convert a trajectory from convention '{self.convention}' to '{target}'")


# ---------------------------------------------------------------------------------------------- reading


def _open_text(path: Path) -> str:
    if not path.exists():
        raise TrajectoryFormatError(f"{path}: file not found")
    if not path.is_file():
        raise TrajectoryFormatError(f"{path}: not a file")
    try:
        return path.read_text(encoding="utf-8-sig")  # utf-8-sig drops a byte-order mark
    except UnicodeDecodeError:
        raise TrajectoryFormatError(f"{path}: not a text file") from None


def _rows(path: Path, text: str, sep: str | None) -> tuple[list[int], list[list[str]], str | None]:
    """Data lines as (line numbers, token lists) and the ``# convention:`` value if one is present."""
    numbers, rows, convention = [], [], None
    for number, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            m = _CONVENTION_LINE.match(s)
            if m and convention is None:
                convention = m.group(1).lower()
            continue
        numbers.append(number)
        rows.append([t.strip() for t in s.split(sep)] if sep else s.split())
    if not rows:
        raise TrajectoryFormatError(f"{path}: empty file (no pose lines)")
    return numbers, rows, convention


def _numbers(path: Path, numbers: list[int], rows: list[list[str]], fmt: str, count: int,
             at_least: bool = False) -> np.ndarray:
    """Token rows -> (N, count) float64, with a ``file:line:`` error for the first bad line."""
    for number, row in zip(numbers, rows):
        if (len(row) < count) if at_least else (len(row) != count):
            want = f"at least {count}" if at_least else f"{count}"
            raise TrajectoryFormatError(f"{path}:{number}: {fmt} needs {want} numbers per line, got {len(row)}")
    try:
        values = np.array([row[:count] for row in rows], dtype=np.float64)
    except ValueError:
        for number, row in zip(numbers, rows):
            for token in row[:count]:
                try:
                    float(token)
                except ValueError:
                    raise TrajectoryFormatError(f"{path}:{number}: '{token}' is not a number") from None
        raise
    bad = np.nonzero(~np.all(np.isfinite(values), axis=1))[0]
    if bad.size:
        raise TrajectoryFormatError(f"{path}:{numbers[bad[0]]}: non-finite value (nan or inf)")
    return values


def _check_positions(path: Path, numbers: list[int], positions: np.ndarray) -> None:
    bad = np.nonzero(np.abs(positions).max(axis=1) > MAX_POSITION_M)[0]
    if bad.size:
        raise TrajectoryFormatError(f"{path}:{numbers[bad[0]]}: a position of {np.abs(positions[bad[0]]).max():.3g} m "
                                    f"is beyond any camera's (at most {MAX_POSITION_M:g} m)")


def _check_quaternions(path: Path, numbers: list[int], quat: np.ndarray) -> None:
    bad = np.nonzero(np.linalg.norm(quat, axis=1) < _MIN_QUAT_NORM)[0]
    if bad.size:
        raise TrajectoryFormatError(
            f"{path}:{numbers[bad[0]]}: quaternion {quat[bad[0]].tolist()} cannot be normalised (norm ~ 0)")


def _convention(path: Path, found: str | None, given: str | None, default: Convention) -> str:
    if given is not None:
        return Convention(given).value
    if found is not None:
        try:
            return Convention(found).value
        except ValueError:
            raise TrajectoryFormatError(f"{path}: unknown '# convention: {found}' header") from None
    return default.value


def read_tum(path: str | Path, convention: str | None = None) -> Trajectory:
    """``timestamp tx ty tz qx qy qz qw`` lines -> Trajectory (convention from a header or ``unknown``)."""
    path = Path(path)
    numbers, rows, found = _rows(path, _open_text(path), None)
    values = _numbers(path, numbers, rows, "TUM", 8)
    _check_positions(path, numbers, values[:, 1:4])
    _check_quaternions(path, numbers, values[:, 4:])
    return Trajectory(G.tum_to_poses(values[:, 1:]), values[:, 0],
                      _convention(path, found, convention, Convention.UNKNOWN))


def read_kitti(path: str | Path, convention: str | None = None,
               timestamps: np.ndarray | None = None) -> Trajectory:
    """12 numbers per line (3x4 row-major) -> Trajectory; the matrices are kept as written (as evo)."""
    path = Path(path)
    numbers, rows, found = _rows(path, _open_text(path), None)
    values = _numbers(path, numbers, rows, "KITTI", 12)
    _check_positions(path, numbers, values[:, [3, 7, 11]])
    poses = np.tile(np.eye(4), (values.shape[0], 1, 1))
    poses[:, :3, :] = values.reshape(-1, 3, 4)
    rot = poses[:, :3, :3]
    ortho = np.abs(np.transpose(rot, (0, 2, 1)) @ rot - np.eye(3)).max(axis=(1, 2))
    bad = np.nonzero((ortho > _MAX_ORTHO_ERROR) | (np.linalg.det(rot) < 0))[0]
    if bad.size:
        raise TrajectoryFormatError(
            f"{path}:{numbers[bad[0]]}: the 3x3 block is not a rotation (max |R^T R - I| = {ortho[bad[0]]:.3g})")
    if timestamps is not None and len(timestamps) != len(poses):
        raise TrajectoryFormatError(f"{path}: {len(poses)} poses but {len(timestamps)} timestamps")
    return Trajectory(poses, timestamps, _convention(path, found, convention, Convention.CAMERA))


def read_tartanair(path: str | Path, convention: str | None = None) -> Trajectory:
    """``tx ty tz qx qy qz qw`` lines (TartanAir ``pose_left.txt``, NED) -> Trajectory without timestamps."""
    path = Path(path)
    numbers, rows, found = _rows(path, _open_text(path), None)
    values = _numbers(path, numbers, rows, "TartanAir", 7)
    _check_positions(path, numbers, values[:, :3])
    _check_quaternions(path, numbers, values[:, 3:])
    return Trajectory(G.tum_to_poses(values), None, _convention(path, found, convention, Convention.NED))


def read_euroc(path: str | Path, convention: str | None = None) -> Trajectory:
    """EuRoC ground-truth csv (``ns, p xyz, q wxyz, ...``) -> Trajectory in seconds, ``body`` frame."""
    path = Path(path)
    numbers, rows, found = _rows(path, _open_text(path), ",")
    values = _numbers(path, numbers, rows, "EuRoC csv", 8, at_least=True)
    _check_positions(path, numbers, values[:, 1:4])
    quat_xyzw = np.roll(values[:, 4:8], -1, axis=1)  # w x y z -> x y z w
    _check_quaternions(path, numbers, quat_xyzw)
    poses = G.se3(G.quat_to_matrix(quat_xyzw), values[:, 1:4])
    return Trajectory(poses, values[:, 0] * 1e-9, _convention(path, found, convention, Convention.BODY))


_READERS = {
    TrajectoryFormat.TUM: read_tum,
    TrajectoryFormat.KITTI: read_kitti,
    TrajectoryFormat.TARTANAIR: read_tartanair,
    TrajectoryFormat.EUROC: read_euroc,
}


def detect_format(path: str | Path) -> TrajectoryFormat:
    """Tell the format from the first data line: commas -> EuRoC, else 8 / 12 / 7 columns."""
    path = Path(path)
    numbers, rows, _ = _rows(path, _open_text(path), None)
    first = " ".join(rows[0])
    if "," in first:
        return TrajectoryFormat.EUROC
    by_count = {8: TrajectoryFormat.TUM, 12: TrajectoryFormat.KITTI, 7: TrajectoryFormat.TARTANAIR}
    if len(rows[0]) in by_count:
        return by_count[len(rows[0])]
    raise TrajectoryFormatError(
        f"{path}:{numbers[0]}: cannot tell the format from {len(rows[0])} columns "
        "(TUM has 8, KITTI 12, TartanAir 7, EuRoC csv is comma-separated); name the format")


def read_trajectory(path: str | Path, fmt: str | TrajectoryFormat | None = None,
                    convention: str | None = None) -> Trajectory:
    """Read any supported format; ``fmt=None`` detects it from the content."""
    fmt = detect_format(path) if fmt is None else TrajectoryFormat(fmt)
    return _READERS[fmt](path, convention=convention)


# ---------------------------------------------------------------------------------------------- writing


def _format_pose(fmt: TrajectoryFormat, pose: np.ndarray, timestamp: float | None) -> str:
    pose = np.asarray(pose, dtype=np.float64)
    if fmt is TrajectoryFormat.KITTI:
        return " ".join(f"{v:.9e}" for v in pose[:3, :].reshape(-1))
    row = G.poses_to_tum(pose[None])[0]
    body = " ".join(f"{v:.9f}" for v in row[:3]) + " " + " ".join(f"{v:.9f}" for v in row[3:])
    if fmt is TrajectoryFormat.TUM:
        return f"{timestamp:.9f} {body}"
    return body


# KITTI and TartanAir files have a fixed convention; TUM files say theirs in the header.
_NATIVE = {TrajectoryFormat.KITTI: Convention.CAMERA.value, TrajectoryFormat.TARTANAIR: Convention.NED.value}
_CONVERTIBLE = {Convention.CAMERA.value, Convention.NED.value}


class TrajectoryWriter(LineWriter):
    """Append one pose per call and flush, so an interrupted run leaves a valid file.

    ``fmt``: tum, kitti or tartanair. ``convention``: that of the poses passed to `write`; KITTI files
    are written in the camera convention and TartanAir files in NED, converting camera <-> NED poses.
    TUM needs a timestamp per pose. Use as a context manager.
    """

    def __init__(self, path: str | Path, fmt: str | TrajectoryFormat, header: Iterable[str] = (),
                 convention: str = Convention.CAMERA.value) -> None:
        self.format = TrajectoryFormat(fmt)
        if self.format is TrajectoryFormat.EUROC:
            raise TrajectoryFormatError("writing EuRoC csv is not supported (use tum, kitti or tartanair)")
        given = Convention(convention).value
        native = _NATIVE.get(self.format, given)
        self._basis = None  # change of basis applied to every pose, if any
        if given != native and {given, native} <= _CONVERTIBLE:
            self._basis = G.NED_FROM_CAM if native == Convention.NED.value else G.NED_FROM_CAM.T
        self.convention = native if self._basis is not None else given
        header_lines = [] if self.format is TrajectoryFormat.KITTI else \
            comment_lines(header) + [f"# convention: {self.convention}"]
        super().__init__(path, header_lines)

    def write(self, pose: np.ndarray, timestamp: float | None = None) -> None:
        """Append a (4, 4) camera-to-world pose; ``timestamp`` in seconds (required for TUM)."""
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise TrajectoryFormatError(f"{self.path}: pose {self.count} must be a finite (4, 4) matrix")
        if self.format is TrajectoryFormat.TUM and timestamp is None:
            raise TrajectoryFormatError(f"{self.path}: TUM needs a timestamp for pose {self.count}")
        if self._basis is not None:
            pose = G.change_basis(pose[None], self._basis)[0]
        self.write_line(_format_pose(self.format, pose, timestamp))


def write_trajectory(path: str | Path, trajectory: Trajectory, fmt: str | TrajectoryFormat,
                     header: Iterable[str] = ()) -> None:
    """Write a whole trajectory; TUM without timestamps uses the frame index as the timestamp."""
    with TrajectoryWriter(path, fmt, header, trajectory.convention) as writer:
        stamps = trajectory.timestamps
        for i, pose in enumerate(trajectory.poses):
            writer.write(pose, float(i) if stamps is None else float(stamps[i]))


def write_tum(path: str | Path, trajectory: Trajectory, header: Iterable[str] = ()) -> None:
    write_trajectory(path, trajectory, TrajectoryFormat.TUM, header)


def write_kitti(path: str | Path, trajectory: Trajectory) -> None:
    write_trajectory(path, trajectory, TrajectoryFormat.KITTI)


def write_tartanair(path: str | Path, trajectory: Trajectory, header: Iterable[str] = ()) -> None:
    write_trajectory(path, trajectory, TrajectoryFormat.TARTANAIR, header)
