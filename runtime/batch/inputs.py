"""mvo-batch's INPUTS -> the sequences to run (`list_sequences`), named by `sequence.name_sequences`.

An input is a video, an image folder or glob (one sequence, as mvo-run reads it), a folder of videos (one
sequence per video), a list file (``.txt`` / ``.csv``, `listfile`) or, with ``--dataset KIND``, a dataset
root searched for every sequence folder of that layout. Paths are made absolute here (not resolved: a
symlinked copy stays its own sequence), since tasks may run with another working directory and mvo-run's
header names the input as given.
"""

from __future__ import annotations

import glob as globlib
import os
from pathlib import Path

from mvoformer.runtime.batch.listfile import read_list
from mvoformer.runtime.batch.sequence import Sequence, name_sequences
from mvoformer.runtime.datasets import DatasetError, DatasetKind, detect_kind
from mvoformer.runtime.errors import InputError
from mvoformer.runtime.frames import IMAGE_SUFFIXES
from mvoformer.runtime.frames import _natural_key as _natural  # the frames' own order, for files and folders

# What a folder's videos are recognised by (a single file given as INPUT is tried as a video whatever its name).
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".ts", ".wmv", ".flv")
LIST_SUFFIXES = (".txt", ".csv")
DATASET_SEARCH_DEPTH = 4  # dataset/sequences/00 is two levels below a KITTI root; room for one more above


def list_sequences(inputs: list[str], dataset: DatasetKind | None = None) -> list[Sequence]:
    """Every sequence of ``inputs`` in the order given (a folder's or a glob's in natural order); one-line
    `InputError` for an input that gives none, and for a sequence listed twice."""
    found: list[Sequence] = []
    for item in inputs:
        if os.path.isfile(item) and item.lower().endswith(LIST_SUFFIXES):
            found += read_list(item)
        elif dataset is not None:
            found += dataset_sequences(item, dataset)
        else:
            found += [Sequence("", path) for path in _media(item)]
    return name_sequences(found)


def _media(item: str) -> list[str]:
    """The video files and image sequences (folders or globs) an input stands for, absolute."""
    if globlib.has_magic(item):
        matches = sorted(globlib.glob(item), key=_natural)
        if not matches:
            raise InputError(f"nothing matches {item}")
        if any(m.lower().endswith(IMAGE_SUFFIXES) for m in matches):  # mvo-run's meaning: one image sequence
            return [os.path.abspath(item)]
        return [p for m in matches for p in _media(m)]
    if not os.path.exists(item):
        raise InputError(f"input not found: {item}")
    if os.path.isfile(item):
        return [os.path.abspath(item)]
    names = sorted(os.listdir(item), key=_natural)
    if any(n.lower().endswith(IMAGE_SUFFIXES) for n in names):
        return [os.path.abspath(item)]
    videos = [os.path.abspath(os.path.join(item, n)) for n in names if n.lower().endswith(VIDEO_SUFFIXES)]
    if not videos:
        raise InputError(f"no images or videos ({', '.join(VIDEO_SUFFIXES[:3])}, ...) in folder {item}")
    return videos


def dataset_sequences(root: str, kind: DatasetKind) -> list[Sequence]:
    """The sequence folders of layout ``kind`` at or below ``root`` (not below a sequence found)."""
    if not os.path.isdir(root):
        raise InputError(f"--dataset {kind.value}: {root} is not a folder")
    found: list[Sequence] = []

    def visit(folder: Path, depth: int) -> None:
        if _is_sequence(folder, kind):
            found.append(Sequence("", os.path.abspath(folder), gt=_kitti_poses(folder) if kind is DatasetKind.KITTI
                                  else None))
        elif depth < DATASET_SEARCH_DEPTH:
            for child in sorted((c for c in folder.iterdir() if c.is_dir()), key=lambda c: _natural(c.name)):
                visit(child, depth + 1)

    visit(Path(root), 0)
    if not found:
        raise InputError(f"no {kind.value} sequence folder at or below {root}")
    return found


def _is_sequence(folder: Path, kind: DatasetKind) -> bool:
    try:
        return detect_kind(folder) is kind
    except DatasetError:  # not a known layout: search on below it
        return False


def _kitti_poses(sequence: Path) -> str | None:
    """The official layout keeps ground truth apart: dataset/sequences/NN and dataset/poses/NN.txt."""
    if (sequence / "poses.txt").exists():
        return None  # the reader takes it from the sequence folder
    poses = sequence.parent.parent / "poses" / f"{sequence.name}.txt"
    return os.path.abspath(poses) if poses.is_file() else None

