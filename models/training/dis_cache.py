"""DIS flow computed once per training pair and cached: ``runtime.dis_flow`` on the frames at the input size.

Each frame is prepared exactly as the runtime prepares it (``frames.read_frame``: decode, RGB float,
resize + centre crop to the input size, ``grey_u8``), and the pair's flow is ``DISFlow(params)(grey_j,
grey_j+1)``: the flow the default model gets at run time for the same frames. The cache is keyed by the
DIS parameters and the input size (one folder each), then by sequence (name + a digest of its folder);
a sequence is complete when its ``complete.txt`` holds the digest of its frames' names, sizes and
modification times (regenerated frames are recomputed). Files are float32 (th, tw, 2).
"""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from mvoformer.models.training.frames import fit_transform, grey, read_frame
from mvoformer.models.training.layout import DatasetIndex, SequenceIndex
from mvoformer.runtime.dis_flow import DISFlow, DISParams

COMPLETE = "complete.txt"


def cache_folder(root: Path, params: DISParams, input_size: tuple[int, int]) -> Path:
    """<root>/dis-<preset>-fs<finest_scale>-vi<iterations>-<H>x<W> (``x`` for a preset's own value)."""
    fs = "x" if params.finest_scale is None else params.finest_scale
    vi = "x" if params.variational_iterations is None else params.variational_iterations
    return Path(root) / f"dis-{params.preset}-fs{fs}-vi{vi}-{input_size[0]}x{input_size[1]}"


def sequence_folder(folder: Path, seq: SequenceIndex) -> Path:
    digest = hashlib.sha256(str(seq.image_dir.resolve()).encode()).hexdigest()[:10]
    return folder / f"{seq.name}-{digest}"


def flow_paths(folder: Path, seq: SequenceIndex) -> tuple[Path, ...]:
    seq_dir = sequence_folder(folder, seq)
    return tuple(seq_dir / f"{j:06d}.npy" for j in range(seq.pairs))


def frames_digest(seq: SequenceIndex) -> str:
    stats = [(p.name, p.stat().st_size, p.stat().st_mtime_ns) for p in seq.images]
    return hashlib.sha256(repr(stats).encode()).hexdigest()[:16]


def _complete(seq_dir: Path, seq: SequenceIndex) -> bool:
    marker = seq_dir / COMPLETE
    return marker.is_file() and marker.read_text().strip() == frames_digest(seq)


def compute_sequence(seq: SequenceIndex, params: DISParams, input_size: tuple[int, int], seq_dir: Path) -> None:
    """Write the sequence's N - 1 flows (each frame decoded and prepared once)."""
    seq_dir.mkdir(parents=True, exist_ok=True)
    dis, fit = DISFlow(params), fit_transform(seq.size, input_size)
    prev = grey(read_frame(seq.images[0], fit))
    for j in range(seq.pairs):
        cur = grey(read_frame(seq.images[j + 1], fit))
        flow = dis(prev, cur)[0].transpose(1, 2, 0)  # (th, tw, 2)
        tmp = seq_dir / f".{j:06d}.tmp.npy"
        np.save(tmp, np.ascontiguousarray(flow, dtype=np.float32))
        os.replace(tmp, seq_dir / f"{j:06d}.npy")  # never a half-written file under the final name
        prev = cur
    (seq_dir / COMPLETE).write_text(frames_digest(seq) + "\n")


def precompute(index: DatasetIndex, params: DISParams, input_size: tuple[int, int], root: Path,
               log: Callable[[str], None] = print) -> tuple[tuple[Path, ...], ...]:
    """Fill the cache for every sequence not yet complete; returns each sequence's flow files."""
    folder = cache_folder(root, params, input_size)
    todo = [s for s in index.sequences if not _complete(sequence_folder(folder, s), s)]
    if todo:
        pairs = sum(s.pairs for s in todo)
        log(f"DIS flow ({params.preset}) at {input_size[0]}x{input_size[1]}: {pairs} pairs of "
            f"{len(todo)} sequences -> {folder}")
        start, done = time.perf_counter(), 0
        threads = cv2.getNumThreads()
        cv2.setNumThreads(1)  # one pair at a time; DIS's own threading gains little at these sizes
        try:
            for seq in todo:
                compute_sequence(seq, params, input_size, sequence_folder(folder, seq))
                done += seq.pairs
                log(f"  {seq.name}: {seq.pairs} pairs ({done}/{pairs}, {time.perf_counter() - start:.1f} s)")
        finally:
            cv2.setNumThreads(threads)
    return tuple(flow_paths(folder, s) for s in index.sequences)
