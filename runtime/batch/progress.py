"""The batch's progress line: sequences finished of all, failures, frames tracked and their rate.

It changes when a sequence finishes, so it is redrawn in place on a terminal and written as one plain line
per finished sequence elsewhere (a log of a long batch reads as a list). A failure is also said at once,
on its own line.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

from mvoformer.runtime.run.report import _duration, _isatty


class BatchProgress:
    def __init__(self, total: int, kept: int, clock: Callable[[], float] = time.perf_counter):
        self.total, self.kept = total, kept
        self.done = self.failed = self.frames = 0
        self.clock = clock
        self.start = clock()
        self._drawn = 0

    def text(self) -> str:
        elapsed = max(self.clock() - self.start, 1e-9)
        finished = self.kept + self.done + self.failed
        return (f"sequences {finished}/{self.total} ({self.done} done, {self.kept} kept, {self.failed} failed); "
                f"{self.frames} frames, {self.frames / elapsed:.1f} frames/s; {_duration(elapsed)} elapsed")

    def finished(self, name: str, frames: int, error: str | None) -> None:
        if error is None:
            self.done += 1
            self.frames += frames
        else:
            self.failed += 1
            self.clear()
            sys.stderr.write(f"warning: sequence {name} failed: {error}\n")
        self.draw()

    def draw(self) -> None:
        line, stream = self.text(), sys.stderr
        if _isatty(stream):
            stream.write("\r" + line.ljust(self._drawn))
            self._drawn = len(line)
        else:
            stream.write(line + "\n")
        stream.flush()

    def clear(self) -> None:
        if self._drawn:
            sys.stderr.write("\r" + " " * self._drawn + "\r")
            sys.stderr.flush()
            self._drawn = 0
