"""Live sources on a stream this test serves itself (MJPEG over HTTP on 127.0.0.1, the sample clip)."""

import time
from pathlib import Path

import numpy as np
import pytest

from mvoformer.runtime.errors import InputError
from mvoformer.runtime.frames import FrameSource
from mvoformer.runtime.live import LiveSource, is_live

from tests.support.mjpeg import mjpeg_stream

SAMPLE = Path(__file__).resolve().parents[2] / "benchmarks" / "sample" / "clip.mp4"


@pytest.fixture(scope="module")
def frames():
    return [f.image for f in FrameSource(str(SAMPLE))]


def test_what_counts_as_live():
    assert all(is_live(s) for s in ("0", "2", "/dev/video0", "rtsp://cam/1", "HTTP://x/y.mjpg", "udp://0:5000"))
    assert not any(is_live(s) for s in ("clip.mp4", "frames/", "frames/*.png", "0.mp4", "video0"))


def test_frames_come_with_increasing_wall_clock_stamps(frames):
    with mjpeg_stream(frames, fps=25, count=200) as url:
        t0 = time.time()
        got = list(LiveSource(url, max_frames=15))
    assert len(got) == 15
    stamps = np.array([f.timestamp for f in got])
    assert np.all(np.diff(stamps) > 0) and t0 - 1 < stamps[0] and stamps[-1] < time.time()
    assert got[0].image.shape == (240, 320, 3)


def test_a_slow_tracker_gets_the_newest_frame_and_the_drops_are_counted(frames):
    with mjpeg_stream(frames, fps=25, count=200) as url:
        source = LiveSource(url, max_frames=6)
        got = []
        for frame in source:
            got.append(frame.index)
            time.sleep(0.2)  # a tracker at 5 FPS on a 25 FPS stream
    gaps = np.diff(got)
    assert np.all(gaps >= 2) and source.dropped >= sum(gaps - 1)


def test_the_stream_ending_ends_the_iteration(frames):
    with mjpeg_stream(frames[:10], fps=50) as url:
        source = LiveSource(url, frame_timeout=1.0)
        got = list(source)
    assert 1 <= len(got) <= 10


def test_an_unreachable_stream_is_one_line():
    with pytest.raises(InputError, match="cannot open the live source"):
        LiveSource("http://127.0.0.1:9/none.mjpg")
