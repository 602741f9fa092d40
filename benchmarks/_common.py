"""Helpers every benchmark needs: provenance of a record, a dataset's frames, ground truth per frame.

numpy + OpenCV only (the runtime's dependencies), so the benchmarks run where the runtime does.
"""

from __future__ import annotations

import datetime as dt
import logging
import os
import platform
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from mvoformer.runtime.datasets import DatasetSequence
from mvoformer.runtime.evaluation.association import nearest_indices
from mvoformer.runtime.frames import Frame
from mvoformer.runtime.preprocess import InputError
from mvoformer.runtime.trajectory import Trajectory

log = logging.getLogger("mvoformer")
ROOT = Path(__file__).resolve().parents[1]


def git_commit(root: Path = ROOT) -> str | None:
    """The checked-out commit, read from ``.git`` files (no git process: the tree is shared)."""
    git = root / ".git"
    try:
        if git.is_file():  # a worktree: "gitdir: <path>"
            git = Path(git.read_text().split(":", 1)[1].strip())
        head = (git / "HEAD").read_text().strip()
        if not head.startswith("ref:"):
            return head
        ref = head.split(":", 1)[1].strip()
        if (git / ref).is_file():
            return (git / ref).read_text().strip()
        packed = git / "packed-refs"
        if packed.is_file():
            for line in packed.read_text().splitlines():
                if line.endswith(" " + ref):
                    return line.split()[0]
    except (OSError, IndexError):
        pass
    return None


def provenance() -> dict:
    """Date, machine and commit of a benchmark record (style.md: every record carries them)."""
    return {
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "machine": {"host": platform.node(), "platform": platform.platform(), "processor": platform.processor(),
                    "cpus": os.cpu_count()},
        "commit": git_commit(),
        "versions": {"python": platform.python_version(), "numpy": np.__version__, "opencv": cv2.__version__},
    }


class SequenceFrames:
    """A dataset's frames as `FrameSource` yields a folder's: after ``start``, every ``stride``-th, at most
    ``max_frames``; files that do not decode are skipped with a warning and counted in ``skipped``."""

    def __init__(self, sequence: DatasetSequence, start: int = 0, stride: int = 1, max_frames: int | None = None):
        if stride < 1:
            raise InputError(f"--stride must be at least 1, got {stride}")
        if start < 0:
            raise InputError(f"--start must be 0 or more, got {start}")
        if max_frames is not None and max_frames < 1:
            raise InputError(f"--max-frames must be at least 1, got {max_frames}")
        self.sequence, self.start, self.stride, self.max_frames = sequence, start, stride, max_frames
        self.skipped = 0

    def __iter__(self) -> Iterator[Frame]:
        yielded = 0
        for i in range(self.start, len(self.sequence), self.stride):
            path = self.sequence.frames[i]
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if image is None or image.size == 0:
                self.skipped += 1
                log.warning("skipping %s: the file does not decode as an image", path)
                continue
            yield Frame(i, float(self.sequence.timestamps[i]), image, path.name)
            yielded += 1
            if self.max_frames and yielded >= self.max_frames:
                return


class GroundTruthLookup:
    """The ground-truth pose of a tracked frame: nearest timestamp within ``max_diff`` s (evo's rule), or
    the frame's index in the source where the ground truth has no timestamps (KITTI, TartanAir files)."""

    def __init__(self, gt: Trajectory, max_diff: float = 0.01):
        self.gt, self.max_diff = gt, max_diff

    def __call__(self, frame: Frame) -> np.ndarray:
        """(4, 4) pose; an `InputError` naming the frame where the ground truth has none for it."""
        if self.gt.timestamps is None:
            if frame.index >= len(self.gt):
                raise InputError(
                    f"ground truth has {len(self.gt)} poses, no pose for frame {frame.index} ({frame.name})")
            return self.gt.poses[frame.index]
        idx, dist = nearest_indices(np.array([frame.timestamp]), self.gt.timestamps)
        if dist[0] > self.max_diff:
            raise InputError(f"no ground-truth pose within {self.max_diff:g} s of frame {frame.name} "
                             f"(t = {frame.timestamp:.6f} s)")
        return self.gt.poses[idx[0]]


def ground_truth_on_frames(gt: Trajectory, indices: list[int], timestamps: np.ndarray) -> Trajectory:
    """A by-index ground truth (KITTI, TartanAir files: one pose per source frame) picked at the tracked
    frames' source ``indices`` and stamped with their ``timestamps``, so start/stride/skips still match."""
    if indices and max(indices) >= len(gt):
        raise InputError(f"ground truth has {len(gt)} poses but frame {max(indices)} was tracked "
                         "(a by-index ground truth needs one pose per source frame)")
    return Trajectory(gt.poses[np.asarray(indices, dtype=np.int64)], timestamps, gt.convention)
