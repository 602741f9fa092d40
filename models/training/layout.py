"""The official training layout, indexed and checked in full before any training starts.

Layout (``Tool/Datasets/multi_dataset.py: Path_set_multi``; written by ``mvoformer.models.synthetic``): a
dataset entry's ``path`` is a root, or a glob of roots; in each root the sorted entries of
``{split}_img/*`` (one folder of ``.png``/``.jpg`` frames per sequence), ``{split}_{flow_dir}/*`` (one
folder of ``N - 1`` ``.npy`` flows, H x W x 2 float, frame j -> j + 1) and ``{split}_pose/*`` (one text
file of ``N`` rows ``tx ty tz qx qy qz qw``, camera-to-world in TartanAir's NED camera frame) are paired
by position. Intrinsics come from the entry's ``intrinsics``, else its ``type`` (the official
DATASET_INTRINSICS), else the sequence's ``intrinsics.txt`` (ours: one line ``fx fy cx cy``).

Targets are the official ``VODataest.py: get_pose_data``: poses read as float32, motions
``inv(P_j) @ P_{j+1}`` as [t, rotvec] in float32, divided by pose_std (in float64), translation
renormalised to unit length (``+ 1e-15``).
"""

from __future__ import annotations

import glob
import hashlib
import struct
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mvoformer.models.mvoformer.config import POSE_STD
from mvoformer.models.training.config import (AUTO_INTRINSICS, DATASET_INTRINSICS, DataConfig, DatasetSpec, TrainConfig,
                                              TrainingFlow)
from mvoformer.runtime.geometry import matrices_to_motions, relative_motions, tum_to_poses

OFFICIAL_IMAGE_SUFFIXES = (".png", ".jpg")  # the official listing's (case-sensitive), not the runtime's
INTRINSICS_FILE = "intrinsics.txt"


class TrainingDataError(ValueError):
    """A training set that does not follow the layout; the one-line message names the file or folder."""


@dataclass(frozen=True)
class SequenceIndex:
    """One sequence: N frames, N - 1 pairs (j, j + 1)."""

    name: str
    image_dir: Path
    images: tuple[Path, ...]  # N, sorted by name
    flows: tuple[Path, ...] | None  # N - 1 stored flows, or None when the flow is computed (DIS)
    size: tuple[int, int]  # (H, W) of every frame
    intrinsics: tuple[float, float, float, float]  # fx, fy, cx, cy at that size
    motions: np.ndarray  # (N - 1, 6) float32 [t, rotvec], NED camera frame
    targets: np.ndarray  # (N - 1, 6) float64: motions / pose_std, unit translation
    repeat: int = 1

    @property
    def pairs(self) -> int:
        return len(self.images) - 1


@dataclass(frozen=True)
class DatasetIndex:
    sequences: tuple[SequenceIndex, ...]

    @property
    def pairs(self) -> int:
        return sum(s.pairs for s in self.sequences)

    def items(self) -> list[tuple[int, int]]:
        """(sequence, pair) of every sample of an epoch: each sequence's pairs ``repeat`` times."""
        out = []
        for i, seq in enumerate(self.sequences):
            out.extend((i, j) for _ in range(seq.repeat) for j in range(seq.pairs))
        return out

    def fingerprint(self) -> str:
        """A digest of what an epoch is made of (names, frame counts, repeats), checked on resume."""
        text = "\n".join(f"{s.image_dir}|{len(s.images)}|{s.repeat}|{s.size}" for s in self.sequences)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def get_pose_targets(rows: np.ndarray, pose_std: tuple[float, ...] = POSE_STD) -> tuple[np.ndarray, np.ndarray]:
    """(N, 7) pose rows -> motions (N - 1, 6) float32 and targets (N - 1, 6) float64 (official get_pose_data)."""
    poses = tum_to_poses(np.asarray(rows, dtype=np.float32).astype(np.float64))
    motions = matrices_to_motions(relative_motions(poses)).astype(np.float32)
    targets = motions / np.asarray(pose_std, dtype=np.float64)
    targets[:, :3] /= np.linalg.norm(targets[:, :3], axis=1, keepdims=True) + 1e-15
    return motions, targets


def image_size(path: Path) -> tuple[int, int]:
    """(H, W) of an image: read from a PNG header, else by decoding."""
    with open(path, "rb") as f:
        head = f.read(24)
    if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
        w, h = struct.unpack(">II", head[16:24])
        return int(h), int(w)
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise TrainingDataError(f"{path}: not a readable image")
    return image.shape[:2]


def _entries(folder: Path, dirs: bool) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_dir() == dirs and not p.name.startswith("."))


def _read_poses(path: Path, frames: int) -> np.ndarray:
    try:
        rows = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except ValueError as error:
        raise TrainingDataError(f"{path}: not a table of numbers ({' '.join(str(error).split())})") from None
    if rows.shape[1:] != (7,):
        raise TrainingDataError(f"{path}: expected 7 columns 'tx ty tz qx qy qz qw', got {rows.shape[1]}")
    if rows.shape[0] != frames:
        raise TrainingDataError(f"{path}: {rows.shape[0]} poses for {frames} frames (one pose per frame needed)")
    bad = np.flatnonzero(~np.isfinite(rows.astype(np.float32)).all(axis=1))  # float32: what training reads
    if bad.size:
        raise TrainingDataError(f"{path}: pose row {bad[0] + 1} is not finite ({bad.size} such rows)")
    norms = np.linalg.norm(rows[:, 3:], axis=1)
    if (norms < 1e-6).any():
        raise TrainingDataError(f"{path}: pose row {int(np.argmax(norms < 1e-6)) + 1} has a zero quaternion")
    return rows


def _intrinsics(spec: DatasetSpec, image_dir: Path, size: tuple[int, int]) -> tuple[float, float, float, float]:
    if spec.intrinsics is not None:
        k = spec.intrinsics
    elif spec.type != AUTO_INTRINSICS:
        k = DATASET_INTRINSICS[spec.type]
    else:
        path = image_dir / INTRINSICS_FILE
        if not path.is_file():
            raise TrainingDataError(f"{path}: missing; give the dataset a 'type' ({', '.join(DATASET_INTRINSICS)}) "
                                    "or 'intrinsics = [fx, fy, cx, cy]'")
        try:
            values = np.loadtxt(path, dtype=np.float64, ndmin=1)
        except ValueError:
            values = np.zeros(0)
        if values.shape != (4,) or not np.isfinite(values).all():
            raise TrainingDataError(f"{path}: expected one line of 4 numbers 'fx fy cx cy'")
        k = tuple(float(v) for v in values)
    if not (k[0] > 0 and k[1] > 0):
        raise TrainingDataError(f"{image_dir}: focal lengths must be positive, got fx={k[0]}, fy={k[1]}")
    return k


def _check_flows(flows: list[Path], flow_dir: Path, size: tuple[int, int]) -> None:
    for path in flows:
        try:
            array = np.load(path, mmap_mode="r")
        except (ValueError, OSError) as error:
            raise TrainingDataError(f"{path}: not a .npy array ({' '.join(str(error).split())})") from None
        if array.shape != (*size, 2) or array.dtype.kind != "f":
            raise TrainingDataError(f"{path}: flow must be float {size[0]} x {size[1]} x 2 like the frames, "
                                    f"got {array.dtype} {tuple(array.shape)}")


def _index_root(root: Path, spec: DatasetSpec, data: DataConfig) -> list[SequenceIndex]:
    split = data.split
    img_root, pose_root = root / f"{split}_img", root / f"{split}_pose"
    for folder in (img_root, pose_root):
        if not folder.is_dir():
            raise TrainingDataError(f"{folder}: missing folder (expected the layout {split}_img/<seq>/, "
                                    f"{split}_pose/<seq>.txt)")
    image_dirs, pose_files = _entries(img_root, dirs=True), _entries(pose_root, dirs=False)
    if not image_dirs:
        raise TrainingDataError(f"{img_root}: no sequence folders")
    if len(image_dirs) != len(pose_files):
        raise TrainingDataError(f"{root}: {len(image_dirs)} sequence folders in {img_root.name} but "
                                f"{len(pose_files)} pose files in {pose_root.name}")
    flow_dirs = None
    if data.flow is TrainingFlow.STORED:
        flow_root = root / f"{split}_{data.flow_dir}"
        if not flow_root.is_dir():
            raise TrainingDataError(f"{flow_root}: missing folder (data.flow = 'stored' reads its .npy flows; "
                                    "use flow = 'dis' to compute flow from the frames)")
        flow_dirs = _entries(flow_root, dirs=True)
        if len(flow_dirs) != len(image_dirs):
            raise TrainingDataError(f"{root}: {len(image_dirs)} sequence folders in {img_root.name} but "
                                    f"{len(flow_dirs)} in {flow_root.name}")
    sequences = []
    for i, (image_dir, pose_file) in enumerate(zip(image_dirs, pose_files)):
        images = [p for p in _entries(image_dir, dirs=False) if p.suffix in OFFICIAL_IMAGE_SUFFIXES]
        if len(images) < 2:
            raise TrainingDataError(f"{image_dir}: {len(images)} frames (.png/.jpg); a sequence needs at least 2")
        size = image_size(images[0])
        odd = next((p for p in images[1:] if image_size(p) != size), None)
        if odd is not None:
            raise TrainingDataError(f"{odd}: {image_size(odd)[1]}x{image_size(odd)[0]} differs from the sequence's "
                                    f"first frame ({size[1]}x{size[0]})")
        rows = _read_poses(pose_file, len(images))
        flows = None
        if flow_dirs is not None:
            flows = [p for p in _entries(flow_dirs[i], dirs=False) if p.suffix == ".npy"]
            if len(flows) != len(images) - 1:
                raise TrainingDataError(f"{flow_dirs[i]}: {len(flows)} flows for {len(images)} frames "
                                        f"(expected {len(images) - 1}, one per consecutive pair)")
            _check_flows(flows, flow_dirs[i], size)
        motions, targets = get_pose_targets(rows)
        sequences.append(SequenceIndex(
            name=image_dir.name, image_dir=image_dir, images=tuple(images),
            flows=None if flows is None else tuple(flows), size=size,
            intrinsics=_intrinsics(spec, image_dir, size), motions=motions, targets=targets, repeat=spec.repeat))
    return sequences


def _roots(spec: DatasetSpec, where: str) -> list[Path]:
    if glob.has_magic(spec.path):
        roots = [Path(p) for p in sorted(glob.glob(spec.path)) if Path(p).is_dir()]
        if not roots:
            raise TrainingDataError(f"{where}.path: no folder matches '{spec.path}'")
        return roots
    root = Path(spec.path)
    if not root.is_dir():
        raise TrainingDataError(f"{where}.path: no such folder '{spec.path}'")
    return [root]


def index_datasets(data: DataConfig) -> DatasetIndex:
    """Every sequence of every dataset entry, fully checked (counts, poses, sizes, flows, intrinsics)."""
    if not data.datasets:
        raise TrainingDataError("data.datasets is empty: add at least one [[data.datasets]] entry with a path")
    sequences = []
    for n, spec in enumerate(data.datasets):
        for root in _roots(spec, f"data.datasets[{n}]"):
            sequences.extend(_index_root(root, spec, data))
    return DatasetIndex(tuple(sequences))


def check_data(config: TrainConfig) -> DatasetIndex:
    """Index and check every sequence (no file is written): every data error of a run comes out here."""
    index = index_datasets(config.data)
    if len(index.items()) // config.batch_size == 0:
        raise ValueError(f"data: {len(index.items())} samples per epoch, fewer than batch_size "
                         f"{config.batch_size} (the last partial batch is dropped, as in the official trainer)")
    return index
