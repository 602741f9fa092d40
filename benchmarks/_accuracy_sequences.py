"""The sequences of the accuracy benchmark: the shared real clips and a synthetic test set, decoded once.

Every sequence is held decoded in memory (tens of MB: KITTI 51 x 1226x370 grey, EuRoC 95 x 752x480 grey,
synthetic 60 x 240x320 BGR), so that both methods get the very same arrays and the decoding / rendering
is outside their timings.

Intrinsics: the real datasets give OpenCV's convention (pixel centres at integers); both methods take
them as ``mvo-run`` and ``python -m benchmarks.classical`` do. The synthetic generator's convention is the
network's (pixel (u, v) looks along ((u + 0.5 - cx) / fx, ...), as the intrinsics layer and training
read it), so the network gets its intrinsics as written and the OpenCV-based baseline gets cx - 0.5, cy - 0.5.

Synthetic seeds: training rendered ``--seed 2026`` (sequence i has seed 2026 * 100003 + i, i < 80); the
test set uses seeds ``SYNTHETIC_SEED + i`` (9000, 9001, ...), kinds cycled driving, handheld, aerial.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from mvoformer.models.synthetic.camera import MotionKind
from mvoformer.models.synthetic.render import render
from mvoformer.models.synthetic.sequence import SequenceSpec, plan_sequence
from mvoformer.runtime import geometry as G
from mvoformer.runtime.datasets import DatasetKind, read_dataset
from mvoformer.runtime.evaluation.association import match_timestamps
from mvoformer.runtime.evaluation.metrics import rotation_angles_deg
from mvoformer.runtime.frames import FrameSource
from mvoformer.runtime.trajectory import Convention, Trajectory

SYNTHETIC_SEED = 9000  # disjoint from training's 2026 * 100003 + i
SYNTHETIC_FPS = 10.0
SYNTHETIC_KINDS = tuple(MotionKind)  # cycled: driving, handheld, aerial


@dataclass(frozen=True)
class SharedClip:
    """A clip of ../shared/data: folder name, dataset kind, and whether the camera (nearly) stands still."""

    name: str
    kind: DatasetKind
    static: bool = False


SHARED_CLIPS = (SharedClip("kitti_seq1", DatasetKind.KITTI),
                SharedClip("euroc_v101_micro", DatasetKind.EUROC, static=True),
                SharedClip("rgbd_dataset_freiburg1_rpy_150", DatasetKind.TUM))  # hand-held, almost pure rotation


@dataclass(frozen=True, eq=False)
class EvalSequence:
    """One benchmark sequence, decoded.

    frames: N decoded images ((H, W) grey or (H, W, 3) BGR uint8, as cv2 decodes them); timestamps (N,)
    seconds; intrinsics / classical_intrinsics: (fx, fy, cx, cy) in pixels of the frames in the network's
    and in OpenCV's pixel convention; ground_truth: camera-to-world, camera convention, with timestamps on
    the frames' clock; group: the table row it belongs to; info: JSON-ready description.
    """

    name: str
    group: str
    frames: tuple[np.ndarray, ...]
    timestamps: np.ndarray
    intrinsics: tuple[float, float, float, float]
    classical_intrinsics: tuple[float, float, float, float]
    ground_truth: Trajectory
    distortion: tuple[float, ...] | None = None
    static: bool = False
    load_seconds: float = 0.0
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.frames)


def load_shared(root: Path, clip: SharedClip, max_frames: int | None = None) -> EvalSequence:
    """Read and decode a shared clip (its first ``max_frames`` frames); DatasetError / InputError when absent
    or broken."""
    t0 = time.perf_counter()
    seq = read_dataset(Path(root) / clip.name, clip.kind)
    if seq.ground_truth is None:
        raise ValueError(f"{seq.root}: no ground truth")
    source = FrameSource.from_paths(seq.frames, seq.timestamps, max_frames=max_frames)
    frames, stamps = [], []
    for frame in source:
        frames.append(frame.image)
        stamps.append(frame.timestamp)
    h, w = frames[0].shape[:2]
    info = {"source": str(seq.root), "dataset": clip.kind.value, "frames": len(frames), "skipped": source.skipped,
            "image_size": [h, w], "intrinsics": list(seq.intrinsics),
            "distortion": None if seq.distortion is None else list(seq.distortion)}
    return EvalSequence(clip.name, clip.name, tuple(frames), np.asarray(stamps, dtype=np.float64), seq.intrinsics,
                        seq.intrinsics, seq.ground_truth, seq.distortion, clip.static, time.perf_counter() - t0, info)


def synthetic_kind(i: int) -> MotionKind:
    return SYNTHETIC_KINDS[i % len(SYNTHETIC_KINDS)]


def render_synthetic(i: int, n_frames: int, size: tuple[int, int], seed0: int = SYNTHETIC_SEED) -> EvalSequence:
    """The i-th synthetic test sequence: seed ``seed0 + i``, kind cycled, (height, width) ``size``.

    Only the images are rendered (``render``, the same call as ``iter_frames``), not the exact flow, which
    neither method uses."""
    t0 = time.perf_counter()
    kind, seed = synthetic_kind(i), seed0 + i
    plan = plan_sequence(SequenceSpec(kind, n_frames, size[0], size[1], seed, fps=SYNTHETIC_FPS))
    frames = tuple(cv2.cvtColor(render(plan.scene, plan.camera, plan.poses[k], k, 1)[0], cv2.COLOR_RGB2BGR)
                   for k in range(n_frames))  # (H, W, 3) BGR, as cv2 would decode the clip
    stamps = np.arange(n_frames, dtype=np.float64) / SYNTHETIC_FPS
    k = plan.camera.intrinsics
    gt = Trajectory(plan.poses, stamps, Convention.CAMERA.value)
    info = {"source": f"mvoformer.models.synthetic seed {seed}", "kind": kind.value, "seed": seed,
            "frames": n_frames, "image_size": list(size), "fps": SYNTHETIC_FPS,
            "intrinsics": [k.fx, k.fy, k.cx, k.cy]}
    return EvalSequence(f"synthetic_{kind.value}_{seed}", f"synthetic {kind.value}", frames, stamps,
                        (k.fx, k.fy, k.cx, k.cy), (k.fx, k.fy, k.cx - 0.5, k.cy - 0.5), gt, None, False,
                        time.perf_counter() - t0, info)


def synthetic_set(count: int, n_frames: int, size: tuple[int, int],
                  seed0: int = SYNTHETIC_SEED) -> Iterator[EvalSequence]:
    """Render the test set one sequence at a time (only one sits in memory)."""
    for i in range(count):
        yield render_synthetic(i, n_frames, size, seed0)


def gt_motion(gt: Trajectory, timestamps: np.ndarray, max_diff: float) -> dict:
    """Mean ground-truth translation (m) and rotation (deg) per frame over the frames that have a pose
    within ``max_diff`` s, the path length and the first-to-last displacement (m): what the estimated
    motion per frame is compared with."""
    poses = gt.poses[match_timestamps(timestamps, gt.timestamps, max_diff)[1]]
    if len(poses) < 2:
        return {"matched": int(len(poses)), "mean_translation_m": None, "mean_rotation_deg": None,
                "path_length_m": None, "displacement_m": None}
    rel = G.relative_motions(poses)  # (M - 1, 4, 4)
    steps = np.linalg.norm(rel[:, :3, 3], axis=1)
    return {"matched": int(len(poses)), "mean_translation_m": float(steps.mean()),
            "mean_rotation_deg": float(rotation_angles_deg(rel[:, :3, :3]).mean()),
            "path_length_m": float(steps.sum()),
            "displacement_m": float(np.linalg.norm(poses[-1, :3, 3] - poses[0, :3, 3]))}
