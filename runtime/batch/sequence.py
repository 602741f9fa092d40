"""One sequence of a batch, and the rule that names its output folder.

Names come from the input's own name, as mvo-run's default output does (a video's stem, a folder's name, a
glob's folder), but of the path as given: a symlinked copy is named by its link. They are unique within a
batch, and the same inputs give the same names, so a rerun finds its earlier outputs.
"""

from __future__ import annotations

import glob as globlib
import os
import re
from dataclasses import dataclass
from pathlib import Path

from mvoformer.runtime.errors import InputError

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


@dataclass(frozen=True)
class Sequence:
    """One unit of work: mvo-run's INPUT and the per-sequence options a list line or dataset gives."""

    name: str  # the output folder under --out
    input: str  # absolute; a glob stays a glob
    intrinsics: str | None = None  # "fx,fy,cx,cy" or an absolute calibration file; None: --intrinsics
    gt: str | None = None  # absolute ground-truth file; None: the dataset's, or none


def name_sequences(sequences: list[Sequence]) -> list[Sequence]:
    """Give every sequence a unique folder name: the input's name, prefixed by as many parent folders as it
    takes to tell apart sequences that share it (``a/clip.mp4``, ``b/clip.mp4`` -> ``a_clip``, ``b_clip``)."""
    seen: dict[str, int] = {}
    for i, s in enumerate(sequences):
        if s.input in seen:
            raise InputError(f"{s.input} is listed twice (entries {seen[s.input] + 1} and {i + 1})")
        seen[s.input] = i
    bases = [_base_name(s.input) for s in sequences]
    parents = [tuple(reversed(Path(_fixed_part(s.input)).parent.parts[1:])) for s in sequences]
    depth = [0] * len(sequences)
    while True:
        names = [_join(parents[i][:depth[i]], bases[i]) for i in range(len(sequences))]
        groups: dict[str, list[int]] = {}
        for i, n in enumerate(names):
            groups.setdefault(n, []).append(i)
        # One more parent helps a group only where the members live in different folders.
        grow = [i for group in groups.values() if len({parents[i] for i in group}) > 1
                for i in group if depth[i] < len(parents[i])]
        if not grow:
            break
        for i in grow:
            depth[i] += 1
    names = _suffix_leftovers(names)
    return [Sequence(n, s.input, s.intrinsics, s.gt) for n, s in zip(names, sequences)]


def _base_name(source: str) -> str:
    path = Path(_fixed_part(source))
    return path.name if globlib.has_magic(source) or os.path.isdir(source) else path.stem  # a missing entry too


def _fixed_part(source: str) -> str:
    """A glob's folder part without the pattern (what its name comes from), or the path itself."""
    parts = Path(source).parts
    fixed = next((i for i, p in enumerate(parts) if globlib.has_magic(p)), len(parts))
    return str(Path(*parts[:fixed])) if globlib.has_magic(source) else source


def _join(parents: tuple[str, ...], base: str) -> str:
    return _UNSAFE.sub("_", "_".join([*reversed(parents), base])) or "sequence"


def _suffix_leftovers(names: list[str]) -> list[str]:
    """Names still equal after every parent is used (``clip.mp4`` and ``clip.avi`` in one folder): -2, -3."""
    out, count = [], {}
    for n in names:
        count[n] = count.get(n, 0) + 1
        out.append(n if count[n] == 1 else f"{n}-{count[n]}")
    return out
