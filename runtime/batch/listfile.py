"""A list of sequences in a text or CSV file: ``path [intrinsics [ground truth]]`` per line.

``.csv``: comma-separated cells (quote ``"fx,fy,cx,cy"``; a first row starting ``path`` is a header);
``.txt``: whitespace-separated, shell quoting. ``#`` starts a comment line. intrinsics is ``fx,fy,cx,cy``
or a calibration file (mvo-run's ``--intrinsics``), empty or ``-`` for the command's ``--intrinsics``.
Relative paths are relative to the list file. Entries are not opened here: a missing or broken one is that
sequence's error line in the report, so one bad entry in a long list does not stop the others.
"""

from __future__ import annotations

import csv
import os
import shlex
from pathlib import Path

from mvoformer.runtime.batch.sequence import Sequence
from mvoformer.runtime.errors import InputError

COLUMNS = ("path", "intrinsics", "gt")


def read_list(path: str) -> list[Sequence]:
    """The entries of the list file ``path`` (unnamed: `name_sequences` names them with the rest)."""
    folder = Path(os.path.abspath(path)).parent
    text = Path(path).read_text(encoding="utf-8-sig")
    rows = _csv_rows(text) if path.lower().endswith(".csv") else _text_rows(text, path)
    entries = []
    for number, cells in rows:
        if not cells or cells[0].startswith("#") or (number == 1 and cells[0].strip().lower() == COLUMNS[0]):
            continue
        cells = [c.strip() for c in cells]
        if len(cells) > len(COLUMNS) or not cells[0]:
            raise InputError(f"{path}:{number}: a line is '{' '.join(COLUMNS)}' (intrinsics and gt optional), "
                             f"got {len(cells)} fields")
        cells += [""] * (len(COLUMNS) - len(cells))
        source, intrinsics, gt = cells
        entries.append(Sequence("", _absolute(folder, source), absolute_intrinsics(folder, intrinsics),
                                _absolute(folder, gt) if gt else None))
    if not entries:
        raise InputError(f"{path}: lists no sequence")
    return entries


def _csv_rows(text: str) -> list[tuple[int, list[str]]]:
    reader = csv.reader(text.splitlines())
    return [(reader.line_num, row) for row in reader]


def _text_rows(text: str, path: str) -> list[tuple[int, list[str]]]:
    rows = []
    for number, line in enumerate(text.splitlines(), 1):
        try:
            rows.append((number, shlex.split(line, comments=True)))
        except ValueError as error:  # an unclosed quote
            raise InputError(f"{path}:{number}: {error}") from None
    return rows


def _absolute(folder: Path, path: str) -> str:
    return os.path.abspath(folder / os.path.expanduser(path))


def absolute_intrinsics(folder: Path, value: str | None) -> str | None:
    """Numbers stay as written; a calibration file (relative to ``folder``) becomes an absolute path."""
    if value is None or value in ("", "-"):
        return None
    candidate = folder / os.path.expanduser(value)
    return os.path.abspath(candidate) if candidate.is_file() else value
