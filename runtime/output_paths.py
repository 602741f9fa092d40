"""Where a command writes, checked before it opens any file for writing.

The rule of every command: each output (mvo-run's trajectory, motions and plot; mvo-eval's plot and JSON)
can be written now (its folder exists, it is no folder, the place is writable), no two outputs are one
file, and no output is a file the command reads (its input video or frames, ground truth, calibration,
model files): nothing a user owns is overwritten by mistake. Files are compared by resolved path (links
followed, ``..`` removed) and, where the output exists, by device and inode (a hard link is the same file
under another name). ``-`` is standard output, for the outputs that allow it; a character device such as
/dev/null takes any output.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Iterable, Mapping
from pathlib import Path

import cv2

from mvoformer.runtime.errors import InputError

STDOUT = Path("-")
IMAGE_OUTPUTS = ("--plot",)  # outputs that OpenCV encodes: their suffix must name a format it writes


class ReadFiles:
    """The files a command reads, by what they are ("the --gt file", "a frame of the input", ...), to look
    an output up in."""

    def __init__(self, reads: Mapping[str, Iterable[str | Path]]):
        self._reads = {what: [os.path.realpath(p) for p in paths] for what, paths in reads.items()}
        self._by_path: dict[str, str] = {}
        for what, paths in self._reads.items():
            for path in paths:
                self._by_path.setdefault(path, what)  # a file read in two roles is named by the first
        self._by_inode: dict[tuple[int, int], str] | None = None  # built once an output exists

    def _inodes(self) -> dict[tuple[int, int], str]:
        if self._by_inode is None:
            self._by_inode = {}
            for what, paths in self._reads.items():
                for path in paths:
                    try:
                        st = os.stat(path)
                    except OSError:
                        continue
                    self._by_inode.setdefault((st.st_dev, st.st_ino), what)
        return self._by_inode

    def find(self, path: Path) -> str | None:
        """What ``path`` is among the files read, or None."""
        found = self._by_path.get(os.path.realpath(path))
        if found is None and path.exists():
            st = os.stat(path)
            found = self._inodes().get((st.st_dev, st.st_ino))
        return found


def check_writable(path: Path, what: str) -> None:
    """An `InputError` naming ``what`` unless ``path`` can be created (or appended to) now; a file made by
    the check is removed again, an existing one is left untouched."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{what} {path} is a folder, not a file name")
    if not path.parent.is_dir():
        raise InputError(f"{what} {path}: the folder {path.parent} does not exist")
    if path.exists() and not (path.is_file() or path.is_char_device()):
        raise InputError(f"{what} {path} is not a regular file")  # a FIFO would block the run until read
    existed = path.exists()
    try:
        with open(path, "a", encoding="utf-8"):
            pass
    except OSError as e:
        raise InputError(f"{what} {path} is not writable ({e.strerror or e})") from None
    if not existed:
        path.unlink()


def _same_file(a: Path, b: Path) -> bool:
    """Two names of one file; a device such as /dev/null takes any number of outputs."""
    if a.is_char_device():
        return False
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    return a.exists() and b.exists() and os.path.samefile(a, b)


def check_outputs(outputs: Mapping[str, Path | None], reads: Mapping[str, Iterable[str | Path]] | None = None,
                  to_stdout: Collection[str] = ()) -> None:
    """Check every given output (option -> path; None: not asked for) by the rule of the module docstring.
    ``reads``: the files the command reads, by what they are; ``to_stdout``: the options that may be ``-``."""
    given = {what: Path(p) for what, p in outputs.items() if p is not None}
    read = ReadFiles(reads or {})
    files: dict[str, Path] = {}
    stdout: str | None = None  # the output that takes standard output
    for what, path in given.items():
        if path == STDOUT:
            if what not in to_stdout:
                raise InputError(f"{what} -: this output cannot go to standard output, name a file")
            if stdout is not None:
                raise InputError(f"{stdout} and {what} both go to standard output")
            stdout = what
            continue
        same = next((w for w, p in files.items() if _same_file(p, path)), None)
        if same is not None:
            raise InputError(f"{same} and {what} are the same file {path}")
        source = read.find(path)
        if source is not None:
            raise InputError(f"{what} {path} is {source}: an output never replaces what the command reads")
        if what in IMAGE_OUTPUTS and not cv2.haveImageWriter(str(path)):
            raise InputError(f"{what} {path}: OpenCV cannot write this image type (name it .png)")
        files[what] = path
    for what, path in files.items():
        check_writable(path, what)
