"""How far an ONNX Runtime output is from the torch output it was traced from, relative to its scale.

``rel = max |ort - torch| / max |torch|``: one number per output that means the same for tokens of unit
scale, motions of 1e-2 and flows of tens of pixels. numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Parity:
    max_abs: float  # max |actual - expected|
    scale: float  # max |expected|
    rel: float  # max_abs / scale (max_abs itself when the expected output is all zeros)

    def within(self, tolerance: float) -> bool:
        return bool(np.isfinite(self.rel)) and self.rel <= tolerance

    def describe(self) -> str:
        return f"max abs {self.max_abs:.3g}, scale {self.scale:.3g}, rel {self.rel:.3g}"

    def as_dict(self) -> dict[str, float]:
        return {"max_abs": self.max_abs, "scale": self.scale, "rel": self.rel}


def rotation_difference_deg(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    """(P, 6) motions [t, rotvec] -> (P,) degrees between their rotation vectors."""
    return np.degrees(np.linalg.norm(got[:, 3:] - want[:, 3:], axis=1))


def parity(actual: np.ndarray, expected: np.ndarray) -> Parity:
    """Compare two arrays of the same shape (shapes differing is an error, not a large number)."""
    actual = np.asarray(actual, dtype=np.float64)
    expected = np.asarray(expected, dtype=np.float64)
    if actual.shape != expected.shape:
        raise ValueError(f"parity: shapes differ, {actual.shape} vs {expected.shape}")
    max_abs = float(np.max(np.abs(actual - expected))) if actual.size else 0.0
    scale = float(np.max(np.abs(expected))) if expected.size else 0.0
    return Parity(max_abs, scale, max_abs / scale if scale > 0 else max_abs)
