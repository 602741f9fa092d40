"""The ONNX Runtime side of benchmarks/fps.py: ``mvoformer.runtime.odometry.Odometry``, what users run.

One ``step`` = one ``Odometry.track`` call (preprocessing, the per-frame graphs of the new frame, the flow
and pose-network graphs of the pair, pose chaining); its per-graph seconds are read from ``Odometry.times``.
No back end (``backend="none"``): the network's speed is measured, as the official loop runs it (the
bundle adjustment would also hold frames back, so a step would not return its own pose).
numpy, OpenCV and onnxruntime only: run as a module it is the ORT memory probe, a child process that never
imports torch (as a user's runtime process):

    python -m benchmarks._fps_ort MODEL_DIR FRAMES.npz --threads 2 --device cpu   # prints one JSON line
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mvoformer.runtime.odometry import Odometry

from benchmarks._fps_frames import Clip, load_saved


@dataclass(frozen=True)
class Step:
    seconds: float  # the whole track() call
    stages: dict[str, float]  # seconds per graph (and preprocess) within it
    motion: np.ndarray | None  # (6,) NED, after pose_std; None for the first frame


class OrtSide:
    def __init__(self, model_dir: str | Path, clip: Clip, device: str, threads: int) -> None:
        # The network chain alone (the back end's cost is measured on its own: benchmarks._fps_backend)
        self.vo = Odometry(model_dir, intrinsics=clip.intrinsics, device=device, threads=threads, bgr=clip.bgr,
                           backend="none")

    @property
    def providers(self) -> list[str]:
        return self.vo.providers

    def step(self, frame: np.ndarray) -> Step:
        before = dict(self.vo.times.seconds)
        t0 = time.perf_counter()
        (pose,) = self.vo.track(frame)  # one final pose per frame: no back end
        seconds = time.perf_counter() - t0
        stages = {k: v - before.get(k, 0.0) for k, v in self.vo.times.seconds.items() if v != before.get(k, 0.0)}
        return Step(seconds, stages, pose.motion)


def peak_rss_mb() -> float:
    """Peak resident set of this process so far, MB: VmHWM from /proc/self/status where there is one.

    ``getrusage(RUSAGE_SELF).ru_maxrss`` (KiB on Linux, the fallback) keeps the parent's peak across
    fork + exec, so in a child process it reads at least the parent's peak; VmHWM is the new image's own.
    """
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def probe(model_dir: str, frames: str, threads: int, device: str) -> dict:
    """Peak RSS of a torch-free process that loads the model and tracks the saved frames."""
    clip = load_saved(frames)
    loaded_before = peak_rss_mb()
    side = OrtSide(model_dir, clip, device, threads)
    after_load = peak_rss_mb()
    for frame in clip.frames:
        side.step(frame)
    return {"side": "ort", "frames": len(clip.frames), "torch_imported": "torch" in sys.modules,
            "peak_rss_mb_before_load": loaded_before, "peak_rss_mb_after_load": after_load,
            "peak_rss_mb": peak_rss_mb()}


def main() -> None:
    parser = argparse.ArgumentParser(description="ORT memory probe of benchmarks/fps.py")
    parser.add_argument("model_dir")
    parser.add_argument("frames")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    print(json.dumps(probe(args.model_dir, args.frames, args.threads, args.device)))


if __name__ == "__main__":
    main()
