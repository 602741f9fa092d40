"""The torch eager side of benchmarks/fps.py, computed the way the official code runs it.

Per pair (t-1, t), as the official inference loop (``infer.py``) does: Sea-RAFT from the two images (fnet
on both frames, the context encoder, the correlation pyramid, ``iterations`` updates, convex upsampling
after every iteration: ``SeaRAFT.forward_all_iterations``, the last flow used), DINOv3 on the new frame
only (``infer.py`` keeps the previous frame's tokens, ``rnn_time=True``), then the pose network; every
bilinear sampler is ``F.grid_sample`` (correlation lookup, deformable attention in plain torch, token
warp). Frames are preprocessed with the runtime's ``Preprocessor``, once per frame, as the ORT side does.
The ratio of the two sides is therefore the one a user of the official code sees; what the ORT side
saves beyond it is fnet once per frame, one upsampling per pair and the gather samplers.

Stage times come from forward hooks on the models' submodules and from Sea-RAFT's own ``stage_timer``
switch (the correlation pyramid, every lookup, every convex upsampling), set on this side's copy of the
model: nothing outside it changes.

Run as a module it is the torch memory probe (a child process):

    python -m benchmarks._fps_torch SOURCES.json FRAMES.npz --threads 2 --height 480 --width 640
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from mvoformer.models.pipeline import with_sampler
from mvoformer.models.sampling import Sampler
from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.dis_flow import DISFlow, grey_u8
from mvoformer.runtime.preprocess import Preprocessor

from benchmarks._fps_frames import Clip, load_saved
from benchmarks._fps_models import Sources, load_torch_models
from benchmarks._fps_ort import Step, peak_rss_mb

# Sea-RAFT stage of each hooked submodule (its stage_timer names "corr" and "upsample" itself).
SEA_RAFT_MODULES = {"fnet": "fnet", "cnet": "cnet", "init_conv": "cnet", "update_block": "updates",
                    "flow_head": "updates", "upsample_weight": "upsample"}
POSE_NETWORK_MODULES = ("resnet", "encoder", "decoder", "head")


@dataclass(frozen=True)
class Frame:
    """What the loop keeps of the previous frame: its array, tensor and DINOv3 tokens (None without DINO)."""

    array: np.ndarray  # (1, 3, H, W) float32 RGB [0, 255]
    image: torch.Tensor  # the same memory as a tensor
    tokens: torch.Tensor | None  # (1, C, h, w)


class StageClock:
    """Seconds per stage name, accumulated by context and hooks (stages must not nest)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self._starts: dict[int, float] = {}

    @contextmanager
    def stage(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] += time.perf_counter() - t0

    def hook(self, module: torch.nn.Module, name: str) -> None:
        def start(mod, args):
            self._starts[id(mod)] = time.perf_counter()

        def stop(mod, args, out):
            self.seconds[name] += time.perf_counter() - self._starts.pop(id(mod))

        module.register_forward_pre_hook(start)
        module.register_forward_hook(stop)

    def take(self) -> dict[str, float]:
        out, self.seconds = dict(self.seconds), defaultdict(float)
        return out


class OfficialTorch:
    """decoded frame -> (seconds, stages, motion) per pair, official-style (see the module docstring)."""

    def __init__(self, models, clip: Clip, input_size: tuple[int, int], threads: int) -> None:
        torch.set_num_threads(threads)
        self.clock = StageClock()
        self.sea_raft = None if models.sea_raft is None else with_sampler(models.sea_raft, Sampler.GRID)
        self.pose_network = with_sampler(models.decoder, Sampler.GRID)
        self.dino = None if models.dino is None else models.dino.eval()
        self.dis = None if models.dis is None else DISFlow(models.dis)
        self.preprocess: Preprocessor | None = None  # built on the first frame (its size)
        self.layer: torch.Tensor | None = None  # (1, 2, H, W) intrinsics layer
        self.clip, self.input_size = clip, input_size
        if self.sea_raft is not None:
            for attr, stage in SEA_RAFT_MODULES.items():
                self.clock.hook(getattr(self.sea_raft, attr), f"sea_raft.{stage}")
            self.sea_raft.stage_timer = lambda stage: self.clock.stage(f"sea_raft.{stage}")
        for attr in POSE_NETWORK_MODULES:  # stage names as the graph's, "decoder"
            self.clock.hook(getattr(self.pose_network, attr), f"decoder.{attr}")
        self._prev: Frame | None = None

    @torch.no_grad()
    def step(self, frame: np.ndarray) -> Step:
        t0 = time.perf_counter()
        if self.preprocess is None:
            self.preprocess = Preprocessor(frame.shape[:2], self.input_size, Intrinsics(*self.clip.intrinsics))
            self.layer = torch.from_numpy(self.preprocess.layer)  # (1, 2, H, W)
        with self.clock.stage("preprocess"):
            image_np = self.preprocess(frame, self.clip.bgr)  # (1, 3, H, W) float32 RGB [0, 255]
            image = torch.from_numpy(image_np)
        tokens = None
        if self.dino is not None:
            with self.clock.stage("dino"):
                tokens = self.dino(image)  # (1, C, h, w): once per frame, kept for the next pair
        prev, self._prev = self._prev, Frame(image_np, image, tokens)
        motion = None
        if prev is not None:
            motion = self._pair(prev, self._prev)
        seconds = time.perf_counter() - t0
        stages = self.clock.take()
        for part in ("sea_raft", "decoder"):
            if part in stages:
                inner = sum(v for k, v in stages.items() if k.startswith(part + "."))
                stages[f"{part}.other"] = max(stages[part] - inner, 0.0)
        return Step(seconds, stages, motion)

    def _pair(self, prev: Frame, cur: Frame) -> np.ndarray:
        if self.sea_raft is not None:
            with self.clock.stage("sea_raft"):
                flow = self.sea_raft.forward_all_iterations(prev.image, cur.image)[0][-1]  # (1, 2, H, W)
        else:
            with self.clock.stage("dis_flow"):
                flow = torch.from_numpy(self.dis(grey_u8(prev.array), grey_u8(cur.array)))
        tokens = () if self.dino is None else (prev.tokens, cur.tokens)
        with self.clock.stage("decoder"):
            out = self.pose_network(flow, self.layer, *tokens)
            motion = self.pose_network.motion(out[0], out[1])  # (1, 6)
        return motion[0].double().numpy()


def probe(sources: dict, frames: str, threads: int, input_size: tuple[int, int]) -> dict:
    """Peak RSS of a process that loads the torch models from the checkpoints and runs the saved frames."""
    clip = load_saved(frames)
    before = peak_rss_mb()
    models = load_torch_models(Sources(**{k: (Path(v) if v and k != "sea_raft_variant" else v)
                                          for k, v in sources.items()}))
    side = OfficialTorch(models, clip, input_size, threads)
    del models
    after_load = peak_rss_mb()
    for frame in clip.frames:
        side.step(frame)
    return {"side": "torch", "frames": len(clip.frames), "peak_rss_mb_before_load": before,
            "peak_rss_mb_after_load": after_load, "peak_rss_mb": peak_rss_mb()}


def main() -> None:
    parser = argparse.ArgumentParser(description="torch memory probe of benchmarks/fps.py")
    parser.add_argument("sources", help="JSON file: Sources.as_dict()")
    parser.add_argument("frames")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--width", type=int, default=640)
    args = parser.parse_args()
    sources = json.loads(Path(args.sources).read_text())
    print(json.dumps(probe(sources, args.frames, args.threads, (args.height, args.width))))


if __name__ == "__main__":
    main()
