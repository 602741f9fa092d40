"""Text files written one line at a time, each line flushed as it is written, so an interrupted run leaves
a valid file: the base of the trajectory and motion writers. The path ``-`` is standard output."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import IO, Iterable, TypeVar

W = TypeVar("W", bound="LineWriter")


def comment_lines(header: Iterable[str]) -> list[str]:
    """Header entries as ``#`` comment lines: an entry holding newlines gives one line per part, and an
    entry that already starts with ``#`` is kept as it is (so no header line can pass for data)."""
    lines = []
    for entry in header:
        for part in str(entry).splitlines() or [""]:
            lines.append(part if part.startswith("#") else f"# {part}".rstrip())
    return lines


class LineWriter:
    """Opens ``path`` for writing (an existing file is replaced; ``-``: standard output, left open at the
    end), writes ``header_lines`` as given, then `write_line` appends one line per call and flushes it;
    ``count`` is the number of lines appended. Use as a context manager."""

    def __init__(self, path: str | Path, header_lines: Iterable[str] = ()) -> None:
        self.path = Path(path)
        self.count = 0
        self._owned = str(path) != "-"
        self._file: IO[str] = open(self.path, "w", encoding="utf-8") if self._owned else sys.stdout
        self._file.write("".join(line + "\n" for line in header_lines))
        self._file.flush()

    def write_line(self, line: str) -> None:
        self._file.write(line + "\n")  # one write per line: a crash leaves whole lines only
        self._file.flush()
        self.count += 1

    def close(self) -> None:
        if self._owned and not self._file.closed:
            self._file.close()

    def __enter__(self: W) -> W:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
