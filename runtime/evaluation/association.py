"""Pose association: evo's nearest-timestamp matching, or by index for trajectories without timestamps.

evo (``sync.associate_trajectories``) takes the trajectory with fewer poses (the estimate when the
counts are equal), and for each of its stamps in order picks ``argmin |t_long - t|`` over the longer
one (the first index on ties), keeping the pair when that difference is at most ``max_diff``. A pose
of the longer trajectory can therefore be matched more than once. We reproduce exactly that result
with a sorted search, falling back to evo's full scan only for the rare queries with tied candidates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mvoformer.runtime.evaluation.errors import EvaluationError
from mvoformer.runtime.trajectory import Trajectory


@dataclass(frozen=True, eq=False)
class Association:
    """Matched pose indices, in matching order: est_indices (M,), gt_indices (M,) int64."""

    est_indices: np.ndarray
    gt_indices: np.ndarray
    by: str  # "timestamps" or "index"
    max_diff: float | None = None

    def __len__(self) -> int:
        return int(self.est_indices.shape[0])


class NearestValues:
    """(V,) values sorted once for any number of `nearest` queries (scale mode ``gt`` looks up every
    frame's timestamp among the same ground-truth stamps)."""

    def __init__(self, values: np.ndarray):
        self.values = np.asarray(values, dtype=np.float64)
        self._order = np.argsort(self.values, kind="stable")
        self._ordered = self.values[self._order]

    def nearest(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each query q: ``np.argmin(np.abs(values - q))`` (first index on ties) and that distance.

        queries (Q,) -> indices (Q,) int64, distances (Q,) float64.
        """
        queries = np.asarray(queries, dtype=np.float64)
        ordered = self._ordered
        n = ordered.shape[0]
        pos = np.searchsorted(ordered, queries)
        left = np.clip(pos - 1, 0, n - 1)
        right = np.clip(pos, 0, n - 1)
        d_left = np.abs(ordered[left] - queries)
        d_right = np.abs(ordered[right] - queries)
        best = np.where(d_right < d_left, right, left)
        dist = np.minimum(d_left, d_right)
        # |v - q| is monotone in v on either side of q, so only the next neighbours can tie with the best.
        ambiguous = (d_left == d_right) & (left != right)
        ambiguous |= (left > 0) & (np.abs(ordered[np.maximum(left - 1, 0)] - queries) == dist)
        ambiguous |= (right < n - 1) & (np.abs(ordered[np.minimum(right + 1, n - 1)] - queries) == dist)
        indices = self._order[best].astype(np.int64)
        for k in np.nonzero(ambiguous)[0]:
            diffs = np.abs(self.values - queries[k])
            indices[k] = int(np.argmin(diffs))
            dist[k] = diffs[indices[k]]
        return indices, dist


def nearest_indices(queries: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`NearestValues(values).nearest(queries)`, for a single batch of queries; values (V,)."""
    return NearestValues(values).nearest(queries)


def match_timestamps(stamps_1: np.ndarray, stamps_2: np.ndarray, max_diff: float = 0.01,
                     offset_2: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """evo's ``matching_time_indices``: every stamp of 1 matched to its nearest in 2 (+offset_2)."""
    stamps_2 = np.asarray(stamps_2, dtype=np.float64) + offset_2
    idx_2, dist = nearest_indices(stamps_1, stamps_2)
    keep = dist <= max_diff
    return np.nonzero(keep)[0].astype(np.int64), idx_2[keep]


def duplicate_timestamps(stamps: np.ndarray | None) -> int:
    """How many timestamps repeat an earlier one (0 without timestamps)."""
    return 0 if stamps is None else int(len(stamps) - np.unique(stamps).size)


def time_span(stamps: np.ndarray) -> str:
    """'[first, last] s' of (N,) timestamps, for error messages."""
    return f"[{stamps.min():.6f}, {stamps.max():.6f}] s"


def associate(est: Trajectory, gt: Trajectory, max_diff: float = 0.01, offset: float = 0.0) -> Association:
    """Pair estimate and ground-truth poses; ``offset`` (s) is added to the estimate's stamps, as evo's
    ``--t_offset``. Without timestamps on either side the poses pair by index (equal counts needed)."""
    if est.timestamps is None or gt.timestamps is None:
        if len(est) != len(gt):
            missing = "the estimate" if est.timestamps is None else "the ground truth"
            raise EvaluationError(
                f"{missing} has no timestamps, so poses pair by index, but the estimate has {len(est)} poses "
                f"and the ground truth {len(gt)}")
        idx = np.arange(len(est), dtype=np.int64)
        return Association(idx, idx.copy(), "index")
    if not max_diff >= 0:
        raise EvaluationError(f"max time difference must be >= 0, got {max_diff}")
    if len(est) > len(gt):  # evo matches the shorter trajectory's stamps into the longer one
        gt_idx, est_idx = match_timestamps(gt.timestamps, est.timestamps, max_diff, offset)
    else:
        est_idx, gt_idx = match_timestamps(est.timestamps, gt.timestamps, max_diff, -offset)
    if est_idx.size == 0:
        raise EvaluationError(
            f"no common timestamps within {max_diff:g} s: the estimate spans {time_span(est.timestamps + offset)}, "
            f"the ground truth {time_span(gt.timestamps)}")
    return Association(est_idx, gt_idx, "timestamps", float(max_diff))
