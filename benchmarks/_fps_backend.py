"""What the geometric back end costs per frame: the bundled default model at 240x320, with and without it.

The same decoded frames run through ``Odometry(backend="none")`` and ``Odometry(backend="ba")`` in
alternating rounds (none, ba, ba, none, ...: ABBA, so load that comes and goes hits both); per round and
side: the wall time of every ``track`` call and the back end's own stage time (``Odometry.times``). The
back end works in bursts (a keyframe adjusts the window), so its cost is reported as the mean per frame of
a whole stream, with the median over rounds; the p90 of single frames shows the bursts. That the cost does
not grow with the stream is shown by the mean of the stream's first and last thirds. numpy, OpenCV,
onnxruntime and GTSAM only.

    python -m benchmarks._fps_backend          # the sample clip, forwards and backwards (240 frames), 4 rounds
    python -m benchmarks._fps_backend --stream DIR --intrinsics fx,fy,cx,cy --view 2   # a VGA clip, the
                                               # back end's tracks on its own pixels (--track-view 2)
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from mvoformer.runtime.backend import make_stage
from mvoformer.runtime.frames import FrameSource
from mvoformer.runtime.odometry import Odometry

from benchmarks._common import SAMPLE, provenance

TARGET_MS = 25.0  # issue 10: the back end adds at most 25 ms per frame at 240x320
TARGET_FPS = 20.0  # ... and the default model stays at 20 FPS or more end to end


def sample_stream(passes: int = 3, source: Path | None = None, intrinsics: tuple[float, ...] | None = None
                  ) -> tuple[list[np.ndarray], tuple[float, ...]]:
    """A clip forwards, backwards, forwards, ... (``passes`` times) and its intrinsics: the bundled sample
    (80 frames) and its own, or ``source`` (a video or image folder) with ``intrinsics``."""
    frames = [f.image for f in FrameSource(str(source or SAMPLE / "clip.mp4"))]
    stream = []
    for i in range(passes):
        stream += frames if i % 2 == 0 else frames[::-1]
    if intrinsics is None:
        intrinsics = tuple(float(v) for v in (SAMPLE / "intrinsics.txt").read_text().split())
    return stream, intrinsics


def one_round(frames: list[np.ndarray], intrinsics: tuple[float, ...], backend: str, threads: int,
              view: float = 1.0) -> dict:
    vo = Odometry(intrinsics=intrinsics, backend=make_stage(backend, view=view), threads=threads)
    per_frame = []
    backend_before = 0.0
    per_frame_backend = []
    for i, frame in enumerate(frames):
        t0 = time.perf_counter()
        vo.track(frame, i / 10.0)
        per_frame.append(time.perf_counter() - t0)
        now = vo.times.seconds.get("backend", 0.0)
        per_frame_backend.append(now - backend_before)
        backend_before = now
    t0 = time.perf_counter()
    vo.finish()
    flush = time.perf_counter() - t0
    ms, ms_backend = 1e3 * np.asarray(per_frame), 1e3 * np.asarray(per_frame_backend)
    third = len(frames) // 3
    return {"ms_per_frame": float(ms.mean()), "backend_ms_per_frame": float(ms_backend.mean()),
            "backend_p90_ms": float(np.percentile(ms_backend, 90)), "backend_max_ms": float(ms_backend.max()),
            "backend_first_third_ms": float(ms_backend[:third].mean()),
            "backend_last_third_ms": float(ms_backend[-third:].mean()), "flush_ms": 1e3 * flush,
            "stages_ms_per_call": vo.times.ms_per_call(),
            "view_size": None if vo.view is None else list(vo.view.crop.dst_size),  # (h, w) the tracks ran on
            "stats": dict(getattr(vo.stage, "stats", {}) or {})}


def measure(rounds: int = 4, passes: int = 3, threads: int = 2, source: Path | None = None,
            intrinsics: tuple[float, ...] | None = None, view: float = 1.0) -> dict:
    """ABBA rounds of both back ends over one stream -> medians over rounds, per side, and per round the
    back end's added ms per frame and ratio against the ``none`` run beside it (its own load). ``view``:
    the ``ba`` side's tracking view (`BackendConfig.view`)."""
    frames, intrinsics = sample_stream(passes, source, intrinsics)
    sides: dict[str, list[dict]] = {"none": [], "ba": []}
    order = []
    for r in range(rounds):
        for backend in (("none", "ba") if r % 2 == 0 else ("ba", "none")):
            sides[backend].append(one_round(frames, intrinsics, backend, threads, view))
            order.append(backend)
    median = {b: {k: float(np.median([x[k] for x in runs])) for k in runs[0] if isinstance(runs[0][k], float)}
              for b, runs in sides.items()}
    ba, none = median["ba"], median["none"]
    added = [b["ms_per_frame"] - n["ms_per_frame"] for b, n in zip(sides["ba"], sides["none"])]
    fps = [1e3 / b["ms_per_frame"] for b in sides["ba"]]
    h, w = frames[0].shape[:2]
    return {"stream": f"{source or 'benchmarks/sample/clip.mp4'} x {passes} (forwards and backwards), "
                      f"{len(frames)} frames, {w}x{h} -> the default model's 240x320", "view": view,
            "rounds": rounds, "order": order,
            "threads": threads, "median": median, "runs": sides,
            "added_ms_per_frame": ba["ms_per_frame"] - none["ms_per_frame"],
            "per_round": {"added_ms_per_frame": added,
                          "ratio": [b["ms_per_frame"] / n["ms_per_frame"] for b, n in zip(sides["ba"], sides["none"])],
                          "fps_with_backend": fps},
            "fps_with_backend": 1e3 / ba["ms_per_frame"], "fps_without": 1e3 / none["ms_per_frame"],
            "targets": {"backend_ms": TARGET_MS, "fps": TARGET_FPS,
                        "verdict": verdict(added, fps)}}


def verdict(added: list[float], fps: list[float]) -> str:
    """'met' where every round meets both targets, 'not met' where none does, else 'inconclusive' (the
    machine's load moved the rounds to both sides: rerun on a quiet machine)."""
    ok = [a <= TARGET_MS and f >= TARGET_FPS for a, f in zip(added, fps)]
    return "met" if all(ok) else "not met" if not any(ok) else "inconclusive"


def view_note(result: dict) -> str:
    return f" --track-view {result['view']:g}" if result["view"] > 1.0 else ""


def markdown(result: dict) -> str:
    ba, none = result["median"]["ba"], result["median"]["none"]
    rows = [
        f"| default model, 240x320 | --backend none | --backend ba{view_note(result)} |",
        "|---|---:|---:|",
        f"| end to end, ms per frame (mean of the stream) | {none['ms_per_frame']:.1f} | {ba['ms_per_frame']:.1f} |",
        f"| frames/s | {result['fps_without']:.1f} | {result['fps_with_backend']:.1f} |",
        f"| back end stage, ms per frame (mean) | {none['backend_ms_per_frame']:.2f} | {ba['backend_ms_per_frame']:.1f} |",
        f"| back end stage, p90 / max of single frames, ms | | {ba['backend_p90_ms']:.1f} / {ba['backend_max_ms']:.0f} |",
        f"| back end, first / last third of the stream, ms per frame | | {ba['backend_first_third_ms']:.1f} / "
        f"{ba['backend_last_third_ms']:.1f} |",
    ]
    per_round = ", ".join(f"{a:.1f}" for a in result["per_round"]["added_ms_per_frame"])
    targets = result["targets"]
    return "\n".join(rows) + (f"\n\nmedians over {result['rounds']} rounds (ABBA) of {result['stream']}; "
                              f"the back end adds {result['added_ms_per_frame']:.1f} ms per frame end to end "
                              f"(per round: {per_round}); targets (at most {targets['backend_ms']:g} ms added, "
                              f"at least {targets['fps']:g} FPS, in every round): {targets['verdict']}.")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--passes", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--stream", type=Path, help="a video or image folder (default: the bundled sample)")
    parser.add_argument("--intrinsics", help="fx,fy,cx,cy of --stream")
    parser.add_argument("--view", type=float, default=1.0, help="the ba side's --track-view")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    if (args.stream is None) != (args.intrinsics is None):
        parser.error("--stream and --intrinsics go together")
    intrinsics = tuple(float(v) for v in args.intrinsics.split(",")) if args.intrinsics else None
    record = provenance()  # date, machine and CPU flags, commit, versions, as every record
    load = {"start": os.getloadavg()}
    record.update(measure(args.rounds, args.passes, args.threads, args.stream, intrinsics, args.view))
    load["end"] = os.getloadavg()
    record["machine"]["load_average"] = load
    print(markdown(record))
    if args.json:
        args.json.write_text(json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()
