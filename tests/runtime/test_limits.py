"""Bounds of machines and clocks: thread counts, frame rates and time tolerances beyond them are refused."""

from __future__ import annotations

import os

import pytest

from mvoformer.runtime.errors import InputError
from mvoformer.runtime.limits import MAX_THREADS_PER_CPU, check_fps, check_threads, check_tolerance


def test_threads():
    most = MAX_THREADS_PER_CPU * (os.cpu_count() or 1)
    check_threads(None)
    check_threads(1)
    check_threads(most)
    check_threads(0, zero_means_default=True)
    with pytest.raises(InputError, match=f"--threads {most + 1} is far beyond this machine's"):
        check_threads(most + 1)
    with pytest.raises(InputError, match="--threads 100000 is far beyond"):
        check_threads(100000)
    with pytest.raises(InputError, match="--threads must be at least 1, got 0"):
        check_threads(0)


@pytest.mark.parametrize("fps, fragment", [
    (float("inf"), "--fps inf is no camera's frame rate"), (1e-320, "--fps 9.99989e-321 is no camera's"),
    (float("nan"), "--fps must be positive, got nan"), (0.0, "--fps must be positive"), (-5, "positive"),
    (1e8, "--fps 1e\\+08 is no camera's"),
])
def test_fps(fps, fragment):
    with pytest.raises(InputError, match=fragment):
        check_fps(fps)


def test_fps_of_real_cameras_pass():
    for fps in (None, 1e-6, 0.5, 30, 240, 1e7):
        check_fps(fps)


@pytest.mark.parametrize("seconds", [float("inf"), float("nan"), -0.01])
def test_tolerance(seconds):
    with pytest.raises(InputError, match="--t-max-diff must be a finite number of seconds, 0 or more"):
        check_tolerance(seconds)
    check_tolerance(0.0)
