"""Calibration frames: real frame pairs through the fp32 model directory, every graph's inputs and outputs kept.

Reduced-precision graphs need both: int8 quantisation reads each graph's activations on realistic
inputs, and every reduced graph is compared with its fp32 graph on the same inputs. Both come from here.
The frames are consecutive pairs (i, i + 1) of a dataset folder (KITTI, TUM RGB-D, TartanAir or EuRoC
layout: its intrinsics and distortion are used), spread evenly over the sequence, preprocessed as the
runtime does and run through the fp32 graphs by the runtime's own motion source (`NetworkMotion`, whose
`GraphChain` wires the graphs; DIS models get their DIS flow there too). numpy, OpenCV, onnxruntime.

The default clip is the shared TUM RGB-D fr1/rpy one beside the checkout: real frames. benchmarks.accuracy
scores the fp32 model on it too (nothing there was calibrated); benchmarks.accuracy_precision leaves out
the clip a reduced model was calibrated on, so no reduced model is scored on its calibration frames.
"""

from __future__ import annotations

import hashlib
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.contract import Graph
from mvoformer.runtime.datasets import DatasetError, read_dataset
from mvoformer.runtime.model_dir import ModelSpec
from mvoformer.runtime.motion.network import NetworkMotion
from mvoformer.runtime.preprocess import Preprocessor
from mvoformer.runtime.providers import Device

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CLIP = REPO_ROOT.parent / "shared" / "data" / "rgbd_dataset_freiburg1_rpy_150"
DEFAULT_PAIRS = 16

Feeds = dict[str, np.ndarray]


class CalibrationError(ValueError):
    """Calibration frames that cannot be used; one line."""


@dataclass(frozen=True)
class CalibrationSet:
    """Every graph's inputs on the calibration pairs and the fp32 graphs' outputs on them.

    feeds[graph][i] and outputs[graph][i] belong to the same run: per-frame graphs ran once per frame
    (both frames of every pair), the flow and pose-network graphs once per pair. ``source`` is what the
    manifest records (folder, layout, the frames used and the sha256 of their files).
    """

    source: dict
    feeds: dict[Graph, list[Feeds]]
    outputs: dict[Graph, list[Feeds]]


def default_source() -> Path:
    if not DEFAULT_CLIP.is_dir():
        raise CalibrationError(f"no calibration frames: the default clip {DEFAULT_CLIP} is not there; pass "
                               "--calibration-frames DIR (a KITTI, TUM, TartanAir or EuRoC sequence folder)")
    return DEFAULT_CLIP


def pair_starts(frames: int, pairs: int) -> list[int]:
    """First frames of ``pairs`` consecutive pairs spread evenly over ``frames`` frames."""
    if frames < 2:
        raise CalibrationError(f"calibration needs at least 2 frames, the clip has {frames}")
    count = min(pairs, frames - 1)
    return sorted({int(round(v)) for v in np.linspace(0, frames - 2, count)})


def calibrate(spec: ModelSpec, folder: str | Path | None = None, pairs: int = DEFAULT_PAIRS,
              threads: int | None = None) -> CalibrationSet:
    """Run ``pairs`` frame pairs of ``folder`` (default: ``DEFAULT_CLIP``) through the fp32 graphs of ``spec``."""
    if pairs < 1:
        raise CalibrationError(f"--calibration-pairs must be at least 1, got {pairs}")
    folder = Path(folder) if folder is not None else default_source()
    try:
        seq = read_dataset(folder)
    except DatasetError as error:
        raise CalibrationError(f"--calibration-frames {folder}: {error}") from None
    starts = pair_starts(len(seq), pairs)
    used = sorted({i for s in starts for i in (s, s + 1)})
    images = {i: _read(seq.frames[i]) for i in used}
    motion = NetworkMotion(spec, Device.CPU, threads)
    feeds: dict[Graph, list[Feeds]] = defaultdict(list)
    outputs: dict[Graph, list[Feeds]] = defaultdict(list)
    run = motion.chain.run

    def recording(graph: Graph, inputs: Feeds) -> Feeds:
        result = run(graph, inputs)
        feeds[graph].append(dict(inputs))
        outputs[graph].append(dict(result))
        return result

    motion.chain.run = recording
    pre = Preprocessor(images[used[0]].shape[:2], spec.input_size, Intrinsics(*seq.intrinsics), seq.distortion)
    for s in starts:
        first, second = (motion.encode(pre(images[i], True)) for i in (s, s + 1))
        motion.pair(first, second, pre.layer, pre.intrinsics)
    digest = hashlib.sha256()
    for i in used:
        digest.update(seq.frames[i].read_bytes())
    source = {"folder": str(folder), "layout": seq.kind.value, "pairs": [[s, s + 1] for s in starts],
              "frames": len(used), "sha256": digest.hexdigest()}
    return CalibrationSet(source, dict(feeds), dict(outputs))


def _read(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise CalibrationError(f"calibration frame {path} does not decode as an image")
    return image
