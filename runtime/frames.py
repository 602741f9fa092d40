"""Frame sources: a video file, an image folder or a glob, with real timestamps.

Timestamps: a video's come from the container (presentation time of each decoded frame). An image
folder's come from the file names when those are timestamps (EuRoC's nanoseconds, TUM's seconds); names
that merely count frames (KITTI's 000000.png, ...) are indices, and their timestamp is index / fps, the
rate being --fps or, assumed, DEFAULT_FPS. ``clock`` says which, for the run's header and summary.

Corrupt frames: an image file that does not decode, or a video frame that fails mid-stream, is skipped
with a warning and counted in ``skipped``; the stream goes on (libpng's own message for the damaged file
is kept off the terminal: the warning says it). A video that yields no frame at all is an error. Only
files are frames: a folder named ``x.png`` is not one.
"""

from __future__ import annotations

import glob as globlib
import logging
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # keep libav's own messages off the terminal
import cv2  # noqa: E402
import numpy as np  # noqa: E402

from mvoformer.runtime.errors import InputError  # noqa: E402

log = logging.getLogger("mvoformer")

# The one list of image suffixes (frame folders, globs and dataset folders): what OpenCV's imread decodes.
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm")
DEFAULT_FPS = 30.0  # the rate of index / fps timestamps where neither --fps nor a video container gives one
# After this many consecutive failed reads a video is taken to have ended (a truncated file).
MAX_CONSECUTIVE_VIDEO_FAILURES = 25


@dataclass(frozen=True)
class Frame:
    index: int  # position in the source, before stride
    timestamp: float  # seconds
    image: np.ndarray  # as decoded: (H, W) grey or (H, W, 3) BGR, uint8/uint16
    name: str


def capture_rate(cap: cv2.VideoCapture) -> float | None:
    """The frame rate a VideoCapture reports, where it is one (finite and positive): None otherwise."""
    rate = cap.get(cv2.CAP_PROP_FPS)
    return float(rate) if np.isfinite(rate) and rate > 0 else None


def _natural_key(path: str):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", os.path.basename(path))]


@dataclass(frozen=True)
class FrameTimes:
    """Timestamps of image files and where they come from."""

    times: list[float]
    clock: str  # for the run's header and summary
    assumed_fps: float | None = None  # the rate of index / fps timestamps that no one gave


def index_clock(fps: float | None, what: str = "frame index") -> tuple[str, float | None]:
    """(the clock's description, the assumed rate or None) of index / fps timestamps."""
    if fps is not None:
        return f"{what} / {fps:g} fps (--fps)", None
    return (f"{what} / {DEFAULT_FPS:g} fps, assumed: the image names are not timestamps (set --fps)",
            DEFAULT_FPS)


def name_timestamps(paths: list[str], fps: float | None) -> FrameTimes:
    """Timestamps of image files from their names, or index / fps where the names are not timestamps."""
    stems = [Path(p).stem for p in paths]
    values: list[float] | None = []
    for s in stems:
        try:
            values.append(float(s))
        except ValueError:
            values = None
            break
    if values:
        ints = [v.is_integer() for v in values]
        counting = all(ints) and all(b - a == 1 for a, b in zip(values, values[1:]))
        if not counting:
            if all(ints) and min(values) > 1e14:  # nanoseconds since the epoch (EuRoC, ROS bags)
                times = FrameTimes([v * 1e-9 for v in values], "image file names (nanoseconds)")
            elif all(b > a for a, b in zip(values, values[1:])):
                times = FrameTimes(values, "image file names (seconds)")  # TUM RGB-D
            else:
                times = None
            if times is not None:
                if fps is not None:
                    log.warning("--fps is not used: the image names are timestamps")
                return times
    clock, assumed = index_clock(fps)
    if assumed is not None:
        log.info("image names are not timestamps: using index / %g fps (set --fps)", assumed)
    rate = fps or DEFAULT_FPS
    return FrameTimes([i / rate for i in range(len(paths))], clock, assumed)


@contextmanager
def _native_stderr_silenced() -> Iterator[None]:
    """File descriptor 2 sent to /dev/null for a moment: libpng writes ``libpng error: IDAT: CRC error`` there
    itself, past Python, for every damaged PNG that OpenCV then reports as undecodable."""
    try:
        saved = os.dup(2)
    except OSError:  # no descriptor 2 at all: nothing to keep quiet
        yield
        return
    quiet = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(quiet, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(quiet)


def list_images(source: str) -> list[str]:
    """Image files of a folder or a glob pattern, in natural order."""
    if os.path.isdir(source):
        paths = [os.path.join(source, f) for f in os.listdir(source) if f.lower().endswith(IMAGE_SUFFIXES)]
        paths = [p for p in paths if os.path.isfile(p)]
        if not paths:
            raise InputError(f"no images ({', '.join(IMAGE_SUFFIXES[:3])}, ...) in folder {source}")
    else:
        paths = [p for p in globlib.glob(source) if p.lower().endswith(IMAGE_SUFFIXES) and os.path.isfile(p)]
        if not paths:
            raise InputError(f"no image files match {source}")
    return sorted(paths, key=_natural_key)


class FrameSource:
    """Iterates the frames of a video, folder or glob after ``start``, every ``stride``-th, at most
    ``max_frames``. ``skipped`` counts corrupt frames passed over."""

    def __init__(self, source: str, fps: float | None = None, start: int = 0, stride: int = 1,
                 max_frames: int | None = None):
        self._set_options(source, fps, start, stride, max_frames)
        has_magic = globlib.has_magic(source)
        if not has_magic and not os.path.exists(source):
            raise InputError(f"input not found: {source}")
        if not has_magic and not (os.path.isfile(source) or os.path.isdir(source)):
            raise InputError(f"input {source} is neither a file nor a folder (a device, a FIFO?)")
        self.is_video = not has_magic and os.path.isfile(source)
        if self.is_video:
            if source.lower().endswith(IMAGE_SUFFIXES):
                raise InputError(f"{source} is a single image: give a video, an image folder or a glob")
            cap = cv2.VideoCapture(source)
            if not cap.isOpened():
                raise InputError(f"cannot open video {source}: not a video file or unsupported codec")
            # Containers may announce no count (0, or a negative sentinel) and no or a nonsensical rate.
            count = cap.get(cv2.CAP_PROP_FRAME_COUNT)
            self.frame_count = int(count) if np.isfinite(count) and count > 0 else 0
            self.video_fps = capture_rate(cap)
            cap.release()
            self.clock = index_clock(fps, "video frame index")[0] if fps else "video container presentation time"
        else:
            paths = list_images(source)
            self._set_images(paths, name_timestamps(paths, fps))

    @classmethod
    def from_paths(cls, paths: list[str | Path], timestamps: list[float], start: int = 0, stride: int = 1,
                   max_frames: int | None = None, clock: str = "given") -> FrameSource:
        """A source over an explicit, ordered list of image files with their timestamps (a dataset's frame
        list, which need not be every image of its folder); ``clock`` says where the timestamps come from."""
        self = cls.__new__(cls)
        self._set_options(str(Path(paths[0]).parent) if paths else "", None, start, stride, max_frames)
        self.is_video = False
        self._set_images([str(p) for p in paths], FrameTimes([float(t) for t in timestamps], clock))
        return self

    def _set_options(self, source: str, fps: float | None, start: int, stride: int, max_frames: int | None):
        if stride < 1:
            raise InputError(f"--stride must be at least 1, got {stride}")
        if start < 0:
            raise InputError(f"--start must be 0 or more, got {start}")
        if max_frames is not None and max_frames < 1:
            raise InputError(f"--max-frames must be at least 1, got {max_frames}")
        self.source, self.fps, self.start, self.stride, self.max_frames = source, fps, start, stride, max_frames
        self.skipped = 0
        self.paths: list[str] = []
        self.times: list[float] = []
        self.video_fps = None
        self.assumed_fps: float | None = None

    def _set_images(self, paths: list[str], times: FrameTimes) -> None:
        if len(times.times) != len(paths):
            raise InputError(f"{len(times.times)} timestamps for {len(paths)} images in {self.source}")
        self.paths, self.times, self.frame_count = paths, times.times, len(paths)
        self.clock, self.assumed_fps = times.clock, times.assumed_fps

    @property
    def rate(self) -> float:
        """Frames per second of index / rate timestamps: --fps, else the video container's, else DEFAULT_FPS."""
        return self.fps or self.video_fps or DEFAULT_FPS

    def _wanted(self, i: int) -> bool:
        return i >= self.start and (i - self.start) % self.stride == 0

    def __len__(self) -> int:
        """The number of frames the iteration will try to yield (before skips)."""
        n = max(0, -(-(self.frame_count - self.start) // self.stride))
        return min(n, self.max_frames) if self.max_frames else n

    def __iter__(self) -> Iterator[Frame]:
        frames = self._video() if self.is_video else self._images()
        yielded = 0
        for frame in frames:
            yield frame
            yielded += 1
            if self.max_frames and yielded >= self.max_frames:
                return

    def _images(self) -> Iterator[Frame]:
        for i, path in enumerate(self.paths):
            if not self._wanted(i):
                continue
            with _native_stderr_silenced():
                image = cv2.imread(path, cv2.IMREAD_UNCHANGED)
            if image is None or image.size == 0:
                self.skipped += 1
                log.warning("skipping %s: the file does not decode as an image", path)
                continue
            yield Frame(i, self.times[i], image, os.path.basename(path))

    def _video(self) -> Iterator[Frame]:
        cap = cv2.VideoCapture(self.source)
        rate = self.rate
        decoded = 0
        i = 0
        failures = 0
        try:
            while True:
                ok, image = cap.read()
                if not ok:
                    # A failed read is the end, unless frames the container announced remain: then the
                    # frame is corrupt, and decoding goes on from the next one.
                    if self.frame_count and i < self.frame_count and failures < MAX_CONSECUTIVE_VIDEO_FAILURES:
                        failures += 1
                        if self._wanted(i):
                            self.skipped += 1
                            log.warning("skipping frame %d of %s: it does not decode", i, self.source)
                        i += 1
                        continue
                    break
                failures = 0
                decoded += 1
                if self._wanted(i):
                    msec = cap.get(cv2.CAP_PROP_POS_MSEC)
                    t = msec / 1000.0 if self.fps is None and msec >= 0 else i / rate
                    yield Frame(i, t, image, f"frame {i}")
                i += 1
        finally:
            cap.release()
        if decoded == 0:
            raise InputError(f"video {self.source} has no decodable frames")
