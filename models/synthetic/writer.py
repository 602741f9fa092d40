"""Write synthetic sequences in the folder layout MVOFormer's training code reads, and read them back.

The official loader (``Tool/Datasets/multi_dataset.py: Path_set_multi`` and ``VODataest.py: VODataset``)
takes a dataset root from the config (``path:``, a glob of roots) and pairs, per root, the sorted
entries of ``{split}_img/*``, ``{split}_flow_sea/*`` and ``{split}_pose/*`` by position. Per sequence:
``{split}_img/<seq>/`` holds the frames (``.png``/``.jpg``, sorted by name, read with ``cv2.imread``
then BGR -> RGB), ``{split}_flow_sea/<seq>/`` one ``.npy`` per consecutive pair (H x W x 2 float32,
pixels, frame j -> j + 1, the j-th pair uses images j and j + 1), and ``{split}_pose/<seq>`` a text
file read with ``np.loadtxt`` (N rows ``tx ty tz qx qy qz qw``, camera-to-world in TartanAir's NED
camera frame; motions are ``inv(P_j) @ P_{j+1}``). N images, N - 1 flows, N poses. Sequence folders
and pose files must sort in the same order, so names are zero-padded: ``0003_driving`` and
``0003_driving.txt``.

Layout written (root = the config's ``path``; split is ``train`` or ``test``)::

    root/
      {split}_img/<seq>/000000.png ...     N frames, 8-bit lossless PNG written by cv2.imwrite from BGR, so
                                           cv2.imread + BGR2RGB (the official loader) gives the rendered RGB
      {split}_img/<seq>/intrinsics.txt     one line "fx fy cx cy" (ours vary per sequence; the official code
                                           takes them per dataset type, so a loader of ours reads this file;
                                           the official image listing skips it: only .png/.jpg are frames)
      {split}_flow_sea/<seq>/000000.npy    N - 1 exact forward flows, float32 (H, W, 2), (dx, dy) pixels
      {split}_pose/<seq>.txt               N poses, NED camera-to-world, with '#' header lines (np.loadtxt skips them)
      {split}_mask/<seq>/000000.npy        N - 1 uint8 (H, W): 1 where the flow is valid (visible in frame j+1);
                                           Path_set_multi lists it, its training and test paths pass mask=None
      {split}_depth/<seq>/000000.npy       N float32 (H, W) z-depth in metres (not read by the official code)
      {split}_dynamic/<seq>/000000.npy     N uint8 (H, W): 1 on independently moving objects (ours only)
      synthetic_{split}.json               what was generated: kind, seed, size, intrinsics, fps per sequence

The principal point follows MVOFormer's intrinsics layer: pixel (u, v) looks along
((u + 0.5 - cx) / fx, (v + 0.5 - cy) / fy, 1). The flow written is the exact flow; a later step may
replace the files in ``{split}_flow_sea`` with flow estimated from the images (DIS, Sea-RAFT).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.geometry import poses_to_tum, tum_to_poses

from .camera import MotionKind
from .sequence import SequencePlan, SequenceSpec, iter_frames, plan_sequence

NED_HEADER = ("camera-to-world poses, TartanAir NED camera frame (x forward, y right, z down), world NED; "
              "tx ty tz qx qy qz qw\nconvention: ned")


def sequence_name(index: int, kind: MotionKind) -> str:
    return f"{index:04d}_{MotionKind(kind).value}"


def write_intrinsics(path: Path, intr: Intrinsics) -> None:
    Path(path).write_text(f"{intr.fx:.10g} {intr.fy:.10g} {intr.cx:.10g} {intr.cy:.10g}\n")


def read_intrinsics_row(path: Path) -> np.ndarray:
    """(4,) [fx, fy, cx, cy] from a one-line text file."""
    values = np.loadtxt(path, ndmin=1)
    if values.shape != (4,):
        raise ValueError(f"{path}: expected one line 'fx fy cx cy', got {values.size} numbers")
    return values


def write_pose_file(path: Path, poses: np.ndarray, header: str, timestamps: np.ndarray | None = None) -> None:
    """Poses (N, 4, 4) as rows [timestamp] tx ty tz qx qy qz qw, under '#' comment lines."""
    rows = poses_to_tum(poses)
    if timestamps is not None:
        rows = np.concatenate([np.asarray(timestamps, dtype=np.float64)[:, None], rows], 1)
    np.savetxt(path, rows, fmt="%.9f", header=header, comments="# ")


def read_pose_file(path: Path) -> np.ndarray:
    """(N, 4, 4) poses from a file of rows tx ty tz qx qy qz qw ('#' lines skipped)."""
    rows = np.loadtxt(path, ndmin=2)
    if rows.shape[1] != 7:
        raise ValueError(f"{path}: expected 7 columns 'tx ty tz qx qy qz qw', got {rows.shape[1]}")
    return tum_to_poses(rows)


def write_sequence(root: Path, plan: SequencePlan, name: str, split: str = "train", depth: bool = True,
                   masks: bool = True) -> Path:
    """Render a planned sequence frame by frame into ``root`` (layout above). Returns its image folder."""
    root = Path(root)
    img_dir = root / f"{split}_img" / name
    flow_dir = root / f"{split}_flow_sea" / name
    dirs = [img_dir, flow_dir, root / f"{split}_pose"]
    if masks:
        dirs += [root / f"{split}_mask" / name, root / f"{split}_dynamic" / name]
    if depth:
        dirs.append(root / f"{split}_depth" / name)
    for d in dirs:
        d.mkdir(parents=True, exist_ok=True)
    for frame in iter_frames(plan):
        stem = f"{frame.index:06d}"
        if not cv2.imwrite(str(img_dir / f"{stem}.png"), cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR)):
            raise OSError(f"cv2.imwrite failed for {img_dir / (stem + '.png')}")
        if depth:
            np.save(root / f"{split}_depth" / name / f"{stem}.npy", frame.depth)
        if masks:
            np.save(root / f"{split}_dynamic" / name / f"{stem}.npy", frame.dynamic.astype(np.uint8))
        if frame.flow is not None:
            np.save(flow_dir / f"{stem}.npy", frame.flow)
            if masks:
                np.save(root / f"{split}_mask" / name / f"{stem}.npy", frame.valid.astype(np.uint8))
    write_intrinsics(img_dir / "intrinsics.txt", plan.camera.intrinsics)
    write_pose_file(root / f"{split}_pose" / f"{name}.txt", plan.poses_ned, NED_HEADER)
    return img_dir


def write_dataset(root: Path, n_sequences: int, n_frames: int, sizes: Iterable[tuple[int, int]] = ((240, 320),),
                  seed: int = 0, split: str = "train", kinds: Iterable[MotionKind] = tuple(MotionKind),
                  supersample: int = 1, depth: bool = True, masks: bool = True, fps: float = 10.0,
                  progress: Callable[[str], None] | None = None) -> list[str]:
    """Generate ``n_sequences`` sequences, cycling through ``kinds`` and the (height, width) ``sizes``;
    sequence i uses seed ``seed * 100003 + i``. Returns the sequence names; writes
    ``synthetic_{split}.json`` beside the folders."""
    kinds = [MotionKind(k) for k in kinds]
    sizes = [(int(h), int(w)) for h, w in sizes]
    if not kinds:
        raise ValueError("kinds: give at least one of " + ", ".join(k.value for k in MotionKind))
    if not sizes:
        raise ValueError("sizes: give at least one (height, width)")
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    records, names = [], []
    for i in range(n_sequences):
        kind = kinds[i % len(kinds)]
        height, width = sizes[i % len(sizes)]
        spec = SequenceSpec(kind, n_frames, height, width, seed * 100003 + i, supersample, fps)
        plan = plan_sequence(spec)
        name = sequence_name(i, kind)
        write_sequence(root, plan, name, split, depth, masks)
        names.append(name)
        k = plan.camera.intrinsics
        records.append({"name": name, "kind": kind.value, "seed": spec.seed, "frames": n_frames,
                        "height": height, "width": width, "fps": fps, "supersample": supersample,
                        "intrinsics": [k.fx, k.fy, k.cx, k.cy]})
        if progress is not None:
            progress(f"{name}: {n_frames} frames")
    meta = {"generator": "mvoformer.models.synthetic", "split": split, "pose_frame": NED_HEADER,
            "intrinsics_convention": "pixel (u, v) looks along ((u + 0.5 - cx) / fx, (v + 0.5 - cy) / fy, 1)",
            "sequences": records}
    (root / f"synthetic_{split}.json").write_text(json.dumps(meta, indent=1))
    return names


@dataclass(frozen=True)
class StoredSequence:
    images: np.ndarray  # (N, H, W, 3) uint8 RGB
    flows: np.ndarray  # (N - 1, H, W, 2) float32
    poses_ned: np.ndarray  # (N, 4, 4)
    intrinsics: np.ndarray  # (4,) fx fy cx cy
    valid: np.ndarray | None  # (N - 1, H, W) bool
    depths: np.ndarray | None  # (N, H, W) float32
    dynamic: np.ndarray | None  # (N, H, W) bool


def _stack_npy(folder: Path) -> np.ndarray | None:
    files = sorted(folder.glob("*.npy"))
    return np.stack([np.load(f) for f in files]) if files else None


def read_sequence(root: Path, name: str, split: str = "train") -> StoredSequence:
    """Read a written sequence back the way the official loader lists it (sorted names, imread + BGR2RGB)."""
    root = Path(root)
    img_dir = root / f"{split}_img" / name
    frames = sorted(p for p in img_dir.iterdir() if p.suffix in (".png", ".jpg"))
    if not frames:
        raise ValueError(f"{img_dir}: no .png/.jpg frames")
    images = np.stack([cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2RGB) for p in frames])
    flows = _stack_npy(root / f"{split}_flow_sea" / name)
    if flows is None or flows.shape[0] != images.shape[0] - 1:
        raise ValueError(f"{root / (split + '_flow_sea') / name}: expected {images.shape[0] - 1} flows, "
                         f"found {0 if flows is None else flows.shape[0]}")
    poses = read_pose_file(root / f"{split}_pose" / f"{name}.txt")
    valid = _stack_npy(root / f"{split}_mask" / name)
    depths = _stack_npy(root / f"{split}_depth" / name)
    dynamic = _stack_npy(root / f"{split}_dynamic" / name)
    return StoredSequence(images, flows, poses, read_intrinsics_row(img_dir / "intrinsics.txt"),
                          None if valid is None else valid.astype(bool), depths,
                          None if dynamic is None else dynamic.astype(bool))
