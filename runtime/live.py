"""Live input: a camera (``0``, ``/dev/video0``) or a network stream (``rtsp://``, ``http://`` MJPEG, ...)
read by OpenCV's VideoCapture, stamped with the wall clock.

Policy when tracking is slower than the stream: a reader thread grabs every frame as it comes and keeps only
the newest; each time the tracker asks for a frame it gets the newest one, and the frames that arrived in
between are dropped and counted (``dropped``), so the run stays current instead of falling ever further
behind. Timestamps are the wall-clock time (seconds since the epoch) when a frame was read. The stream
ends when the source stops delivering frames for ``frame_timeout`` seconds, at ``max_frames``, or on
Ctrl-C (the run's own handling).
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterator

os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # keep libav's own messages off the terminal
import cv2  # noqa: E402
import numpy as np  # noqa: E402

from mvoformer.runtime.errors import InputError  # noqa: E402
from mvoformer.runtime.frames import DEFAULT_FPS, Frame, capture_rate  # noqa: E402

STREAM_PREFIXES = ("rtsp://", "rtsps://", "rtmp://", "http://", "https://", "udp://", "tcp://", "srt://")


def is_live(source: str) -> bool:
    """A camera index (``0``), a video device (``/dev/video0``) or a stream URL."""
    return source.isdigit() or source.startswith("/dev/video") or source.lower().startswith(STREAM_PREFIXES)


def _capture(source: str) -> cv2.VideoCapture:
    return cv2.VideoCapture(int(source)) if source.isdigit() else cv2.VideoCapture(source)


class LiveSource:
    """Iterates the frames of a live source (see the module docstring); ``max_frames`` frames at most."""

    is_video = True
    frame_count = 0  # unknown: a live source has no length
    start, stride, fps, assumed_fps = 0, 1, None, None
    clock = "wall clock when each frame was read (live source)"

    def __init__(self, source: str, max_frames: int | None = None, frame_timeout: float = 5.0):
        if max_frames is not None and max_frames < 1:
            raise InputError(f"--max-frames must be at least 1, got {max_frames}")
        self.source, self.max_frames, self.frame_timeout = source, max_frames, frame_timeout
        self.cap = _capture(source)
        if not self.cap.isOpened():
            raise InputError(f"cannot open the live source {source}: no such camera, or the stream does not answer")
        self.video_fps = capture_rate(self.cap)  # a camera may report 0, NaN or nonsense
        self.skipped = 0  # frames that did not decode: a live source has none to skip, only drops
        self.dropped = 0  # frames that arrived while the tracker was busy
        self._cond = threading.Condition()
        self._newest: tuple[int, float, np.ndarray] | None = None
        self._ended = False
        self._stop = False
        self._thread = threading.Thread(target=self._read, name="mvoformer-live", daemon=True)
        self._thread.start()

    @property
    def rate(self) -> float:
        return self.video_fps or DEFAULT_FPS

    def __len__(self) -> int:
        return self.max_frames or 0  # unknown without --max-frames

    def _read(self) -> None:
        grabbed, last_ok = 0, time.monotonic()
        while not self._stop:
            ok, image = self.cap.read()
            now = time.time()
            if not ok or image is None:
                if time.monotonic() - last_ok > self.frame_timeout:
                    break
                time.sleep(0.01)
                continue
            last_ok = time.monotonic()
            with self._cond:
                self._newest = (grabbed, now, image)
                self._cond.notify_all()
            grabbed += 1
        with self._cond:
            self._ended = True
            self._cond.notify_all()

    def __iter__(self) -> Iterator[Frame]:
        taken, last = 0, -1
        try:
            while self.max_frames is None or taken < self.max_frames:
                with self._cond:
                    while not self._ended and (self._newest is None or self._newest[0] == last):
                        self._cond.wait(timeout=0.5)
                    if self._newest is None or self._newest[0] == last:
                        return  # the stream ended
                    index, stamp, image = self._newest
                self.dropped += index - last - 1
                last = index
                taken += 1
                yield Frame(index, stamp, image, f"{self.source} frame {index}")
        finally:
            self.close()

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2.0)
        self.cap.release()
