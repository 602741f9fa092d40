"""Helpers every benchmark needs: provenance of a record, ground truth per frame.

numpy + OpenCV only (the runtime's dependencies), so the benchmarks run where the runtime does.
"""

from __future__ import annotations

import datetime as dt
import os
import platform
from pathlib import Path

import cv2
import numpy as np

from mvoformer.runtime.evaluation.association import nearest_indices
from mvoformer.runtime.frames import Frame
from mvoformer.runtime.preprocess import InputError
from mvoformer.runtime.trajectory import Trajectory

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
