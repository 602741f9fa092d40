"""Per-pair step lengths from ground truth, for scale mode ``gt`` (the TartanVO / MVOFormer protocol).

Each frame is matched to the ground-truth pose nearest in time, within ``t_max_diff`` as mvo-eval and
evo associate; the length of the step (t_prev -> t) is the distance between the two matched GT positions,
which equals the norm of the GT relative translation in any convention. A pair whose frames have no
GT pose that close (a gap in the GT) keeps the previous pair's length, or before any match the median GT
speed times the pair's time difference; such pairs are counted in ``unmatched``.
"""

from __future__ import annotations

import numpy as np

from mvoformer.runtime.evaluation.association import NearestValues, match_timestamps, time_span
from mvoformer.runtime.errors import InputError
from mvoformer.runtime.trajectory import Trajectory


def require_common_timestamps(gt: Trajectory, frame_times: np.ndarray, t_max_diff: float, name: str) -> int:
    """The number of frames with a GT pose within ``t_max_diff``; an `InputError` if fewer than two."""
    if gt.timestamps is None:
        raise InputError(f"{name}: the ground truth has no timestamps")
    frame_times = np.asarray(frame_times, dtype=np.float64)
    if frame_times.size == 0:
        return 0
    matched = match_timestamps(frame_times, gt.timestamps, t_max_diff)[0].size
    if matched < 2:
        raise InputError(
            f"{name}: {'no' if matched == 0 else 'only one'} common timestamp{'s' if matched == 0 else ''} "
            f"within {t_max_diff:g} s: the frames span {time_span(frame_times)}, the ground truth "
            f"{time_span(gt.timestamps)}")
    return matched


class GroundTruthSteps:
    """``length(t_prev, t)`` -> the GT distance travelled between two frame timestamps (seconds)."""

    def __init__(self, gt: Trajectory, t_max_diff: float = 0.01):
        if gt.timestamps is None:
            raise InputError("scale mode 'gt' needs ground truth with timestamps")
        self.stamps = gt.timestamps
        self._nearest = NearestValues(self.stamps)  # sorted once, looked up twice per frame
        self.positions = gt.positions
        self.t_max_diff = float(t_max_diff)
        dt = np.diff(self.stamps)
        dist = np.linalg.norm(np.diff(self.positions, axis=0), axis=1)
        ok = dt > 0
        self.median_speed = float(np.median(dist[ok] / dt[ok])) if ok.any() else 0.0  # m/s
        self.unmatched = 0
        self._last: float | None = None

    def position(self, t: float) -> np.ndarray | None:
        """(3,) GT position nearest in time to ``t``, or None when none is within ``t_max_diff``."""
        index, dist = self._nearest.nearest(np.array([t], dtype=np.float64))
        return self.positions[index[0]] if dist[0] <= self.t_max_diff else None

    def length(self, t_prev: float, t: float) -> float:
        a, b = self.position(t_prev), self.position(t)
        if a is None or b is None:
            self.unmatched += 1
            return self._last if self._last is not None else self.median_speed * abs(t - t_prev)
        self._last = float(np.linalg.norm(b - a))
        return self._last
