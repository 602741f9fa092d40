"""What a run tells its user while it goes and when it ends: a progress line, warnings, a summary.

The progress line is redrawn in place on a terminal; where stderr is a pipe or a log file it becomes a
plain line every ``interval`` seconds (no carriage returns in logs). Warnings of the ``mvoformer``
logger clear the line first, so they never land in the middle of it.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import IO, TYPE_CHECKING, Callable

from mvoformer.runtime.contract import Graph

if TYPE_CHECKING:
    from mvoformer.runtime.evaluation import Comparison

TTY_REFRESH_S = 0.1  # redraw at most this often on a terminal
LOG_INTERVAL_S = 30.0  # one plain line this often elsewhere
STAGE_ORDER = ("preprocess", Graph.FLOW_FEATURES.value, Graph.DINO.value, Graph.FLOW.value, "dis_flow",
               Graph.POSE_NETWORK.value, "backend")  # the stage table's rows, in the order a pair runs them


def _isatty(stream: IO[str]) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # a closed or stream-like object
        return False


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}" if seconds >= 3600 \
        else f"{seconds // 60}:{seconds % 60:02d}"


class Progress:
    """``update(frames)`` after each frame; ``clear()`` before printing anything else; ``close()`` at the end.

    Written here rather than with typer.progressbar (click's): a warning mid-run (a corrupt frame) must
    clear the line and have it redrawn, and when stderr is not a terminal (nohup, CI logs) click prints
    only the label, where a run of hours needs a line every ``interval`` seconds.

    total: frames expected (None or 0 when unknown: a video without a frame count); stream: None means
    ``sys.stderr`` as it is at each write (so a test runner's capture is honoured).
    """

    def __init__(self, total: int | None, stream: IO[str] | None = None, interval: float = LOG_INTERVAL_S,
                 clock: Callable[[], float] = time.perf_counter, quiet: bool = False):
        self.total = total or None
        self.quiet = quiet  # --quiet: no line at all
        self._stream = stream
        self.interval = interval
        self.clock = clock
        self.start = clock()
        self.frames = 0
        self._drawn = 0  # characters of the line now on the terminal
        self._last = self.start  # the first line comes one refresh interval in

    @property
    def stream(self) -> IO[str]:
        return self._stream if self._stream is not None else sys.stderr

    def text(self) -> str:
        elapsed = max(self.clock() - self.start, 1e-9)
        fps = self.frames / elapsed
        if self.total:
            done = f"frame {self.frames}/{self.total} ({100.0 * self.frames / self.total:.0f}%)"
            eta = f", eta {_duration((self.total - self.frames) / fps)}" if fps > 0 and self.frames < self.total else ""
        else:
            done, eta = f"frame {self.frames}", ""
        return f"{done}  {fps:.1f} FPS, {_duration(elapsed)} elapsed{eta}"

    def update(self, frames: int) -> None:
        self.frames = frames
        if self.quiet:
            return
        now = self.clock()
        tty = _isatty(self.stream)
        if now - self._last < (TTY_REFRESH_S if tty else self.interval):
            return
        self._last = now
        line = self.text()
        if tty:
            self.stream.write("\r" + line.ljust(self._drawn))
            self._drawn = len(line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def clear(self) -> None:
        if self._drawn:
            self.stream.write("\r" + " " * self._drawn + "\r")
            self.stream.flush()
            self._drawn = 0

    def close(self) -> None:
        self.clear()


class WarningHandler(logging.Handler):
    """``warning: <message>`` (``note:`` below WARNING) on stderr, the progress line cleared first, each
    distinct message once (one per graph session would repeat the same provider fallback)."""

    def __init__(self, progress: Progress | None = None, level: int = logging.INFO):
        super().__init__(level)
        self.progress = progress
        self._seen: set[str] = set()

    def emit(self, record: logging.LogRecord) -> None:
        message = " ".join(record.getMessage().split())
        if message in self._seen:
            return
        self._seen.add(message)
        if self.progress is not None:
            self.progress.clear()
        prefix = "warning" if record.levelno >= logging.WARNING else "note"
        sys.stderr.write(f"{prefix}: {message}\n")
        sys.stderr.flush()


@dataclass
class RunResult:
    """What a run did, and what it has to say about it (``report``: the summary, evaluation and plot lines)."""

    frames: int = 0  # poses written
    motions: int = 0  # motions written (frames - 1 once running)
    skipped: int = 0  # corrupt frames passed over
    dropped: int = 0  # live sources: frames that came while the tracker was busy (the newest is tracked)
    seconds: float = 0.0  # wall time of the tracking loop
    interrupted: bool = False
    error: Exception | None = None  # an input error mid-stream, or too few frames: the run's exit status
    report: str = ""
    comparison: Comparison | None = None  # the evaluation against the ground truth, where there is one

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


def stage_table(seconds: dict[str, float], calls: dict[str, int]) -> list[str]:
    """Lines of per-stage time: calls, total s, ms per call, calls per second."""
    stages = [s for s in STAGE_ORDER if calls.get(s)] + sorted(s for s in calls if s not in STAGE_ORDER and calls[s])
    lines = [f"{'stage':<15}{'calls':>7}{'total s':>10}{'ms/call':>10}{'FPS':>10}"]
    for s in stages:
        n, t = calls[s], seconds[s]
        lines.append(f"{s:<15}{n:>7d}{t:>10.3f}{1e3 * t / n:>10.2f}{(n / t if t > 0 else float('inf')):>10.1f}")
    return lines


def format_summary(result: RunResult, seconds: dict[str, float], calls: dict[str, int], *,
                   trajectory: str, motions: str | None = None, gt_unmatched: int = 0,
                   t_max_diff: float = 0.01) -> str:
    """The end-of-run summary: frames, skips, time and FPS overall and per stage, files written."""
    state = " (interrupted)" if result.interrupted else (" (stopped by an error)" if result.error else "")
    lines = [
        f"frames:        {result.frames} tracked, {result.motions} motions, {result.skipped} corrupt "
        f"frame{'s' if result.skipped != 1 else ''} skipped{state}",
        f"time:          {result.seconds:.2f} s, {result.fps:.2f} FPS overall",
    ]
    if result.dropped:
        lines.append(f"live:          {result.dropped} frames dropped: they came while the tracker was busy, and "
                     "the newest frame is always the one tracked")
    if gt_unmatched:
        lines.append(f"warning:       {gt_unmatched} pair(s) had no ground-truth pose within {t_max_diff:g} s: "
                     "their step length is the previous pair's")
    lines.append(f"trajectory:    {trajectory} ({result.frames} poses)")
    if motions is not None:
        lines.append(f"motions:       {motions} ({result.motions} lines)")
    if calls:
        lines += [""] + stage_table(seconds, calls)
    return "\n".join(lines)


@contextmanager
def warnings_to_stderr(progress: Progress | None = None) -> Iterator[WarningHandler]:
    """Route the ``mvoformer`` logger to `WarningHandler` for the duration of a command (restored after,
    so repeated in-process runs do not pile up handlers)."""
    logger = logging.getLogger("mvoformer")
    handler = WarningHandler(progress)
    level, propagate = logger.level, logger.propagate
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    logger.propagate = False
    try:
        yield handler
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
        logger.propagate = propagate
