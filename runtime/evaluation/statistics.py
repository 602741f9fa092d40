"""evo's error statistics: rmse, mean, median, std (population), min, max, sse."""

from __future__ import annotations

import numpy as np

STATISTICS = ("rmse", "mean", "median", "std", "min", "max", "sse")


def error_statistics(errors: np.ndarray) -> dict[str, float]:
    """(N,) errors -> {rmse, mean, median, std, min, max, sse}, as evo's ``get_all_statistics``."""
    e = np.asarray(errors, dtype=np.float64)
    sq = e * e
    return {
        "rmse": float(np.sqrt(np.mean(sq))),
        "mean": float(np.mean(e)),
        "median": float(np.median(e)),
        "std": float(np.std(e)),
        "min": float(np.min(e)),
        "max": float(np.max(e)),
        "sse": float(np.sum(sq)),
    }
