"""Bounds of what machines and clocks have, for the options that name them: threads, frame rates, time
tolerances. A value beyond them is refused up front in one line, where it would otherwise hang a run
(100000 threads per graph), write timestamps that are all zero (an infinite frame rate) or infinite (a
subnormal one), or match every pose to any other (an infinite tolerance).
"""

from __future__ import annotations

import math
import os

from mvoformer.runtime.errors import InputError

MAX_THREADS_PER_CPU = 4  # beyond this, threads only wait on each other (and each graph has its own pool)
MIN_FPS = 1e-6  # one frame in 11.6 days
MAX_FPS = 1e7  # 0.1 us between frames: TUM files keep 9 decimals, so timestamps stay distinct


def max_threads() -> int:
    return MAX_THREADS_PER_CPU * (os.cpu_count() or 1)


def check_threads(threads: int | None, option: str = "--threads", zero_means_default: bool = False) -> None:
    """At least 1 (or 0 where 0 keeps the library's default) and at most `max_threads`."""
    if threads is None:
        return
    low = 0 if zero_means_default else 1
    if threads < low:
        raise InputError(f"{option} must be at least {low}, got {threads}")
    if threads > max_threads():
        raise InputError(f"{option} {threads} is far beyond this machine's {os.cpu_count() or 1} CPUs "
                         f"(at most {max_threads()})")


def check_fps(fps: float | None) -> None:
    """A finite rate between MIN_FPS and MAX_FPS frames per second."""
    if fps is None:
        return
    if not fps > 0:
        raise InputError(f"--fps must be positive, got {fps:g}")
    if not MIN_FPS <= fps <= MAX_FPS:
        raise InputError(f"--fps {fps:g} is no camera's frame rate (between {MIN_FPS:g} and {MAX_FPS:g})")


def check_tolerance(seconds: float, option: str = "--t-max-diff") -> None:
    """A finite, non-negative time difference."""
    if not (math.isfinite(seconds) and seconds >= 0):
        raise InputError(f"{option} must be a finite number of seconds, 0 or more, got {seconds:g}")
