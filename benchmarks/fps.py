"""Frames per second of the ONNX Runtime odometry at the model's size (480x640), beside the torch eager
pipeline computed the way the official code runs it, on the same weights and the same frames.

What users measure: per-graph and end-to-end latency per frame (median and p90 over ``--pairs`` pairs after
``--warmup`` warm-up pairs), FPS, peak RSS, parameter counts. The torch side (``_fps_torch``) runs, per
pair, what the official inference loop (``infer.py``) runs: Sea-RAFT on both images with convex
upsampling after every iteration, DINOv3 on the new frame (the previous frame's tokens kept), the pose
network, every sampler ``F.grid_sample``; the ORT side (``_fps_ort``) is ``runtime.Odometry``. Their
motions must agree within ``export.registry.PIPELINE_MOTION_TOLERANCE``.

Noise: the two sides alternate in blocks of ``--block`` pairs, ABBA (ORT then torch on block 0, torch then
ORT on block 1, ...), both on the same pairs, so load that comes and goes on a shared machine hits both.
Both use ``--threads`` (torch.set_num_threads, ORT intra-op threads). Peak RSS per side comes from child
processes (``getrusage``) that load one side only and run a few pairs: the ORT one never imports torch.

``--precision fp32,int8`` (``fp16`` with a GPU ``--device``) adds an ORT side per reduced precision, made
from the fp32 model directory by ``mvo-export --from-model`` and cached (``--cache-dir``/reduced; ``_reduced``,
``_fps_precision``): int8
as mvo-export keeps it on this CPU (graphs where int8 measured faster), or every graph with ``--int8-all``.

Without ``--model``, random-weight checkpoints in the official layouts (MVOFormer full with DINOv3
ViT-S+/16 inside, Sea-RAFT ``--sea-raft-variant``) are written and exported once into a cache
(``_fps_models``); with ``--model DIR`` the torch side needs the checkpoints DIR was exported from.

    python -m benchmarks.fps                                   # random weights, 480x640, KITTI clip
    python -m benchmarks.fps --model models/mvoformer --mvoformer MVOFormer.pth --sea-raft S.pth
    python -m benchmarks.fps --tiny --pairs 3 --warmup 1 --json /tmp/fps.json   # a smoke run
    python -m benchmarks.fps --precision fp32,int8                           # the precision rows
"""

from __future__ import annotations

import datetime as dt
import json
import os
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.errors import one_line_errors
from mvoformer.runtime.model_dir import load_model_dir
from mvoformer.runtime.precision import Precision
from mvoformer.runtime.preprocess import Preprocessor

from benchmarks import _fps_backend as backend_mod
from benchmarks import _fps_frames as frames_mod
from benchmarks import _fps_models as models_mod
from benchmarks import _fps_precision as precision_mod
from benchmarks import _fps_report as report
from benchmarks._common import ROOT, git_commit, provenance
from benchmarks._fps_ort import OrtSide, peak_rss_mb
from benchmarks._fps_profile import profile_graphs
from benchmarks._reduced import reduced_model

RESULTS = ROOT / "benchmarks" / "results"
TARGET_SPEEDUP = 1.5  # issue 6: ORT >= 1.5x faster per frame than the official-style torch pipeline
PROBE_PAIRS = 3
SHARED_NOTE = ("measured on a shared machine: other processes ran on the same cores, so absolute times are "
               "pessimistic and noisy; the two sides were interleaved so that load hits both")


@dataclass(frozen=True)
class FpsOptions:
    model: Path | None = None
    mvoformer: Path | None = None
    sea_raft: Path | None = None
    dinov3: Path | None = None
    sea_raft_variant: str = "S"
    pairs: int = 30
    warmup: int = 3
    block: int = 5
    threads: int = 2
    device: str = "cpu"
    frames: str | None = None
    skip_torch: bool = False
    tiny: bool = False
    profile: bool = True
    probes: bool = True
    cache_dir: Path | None = None
    rebuild: bool = False
    seed: int = 0
    omp_wait_policy: str = "passive"
    precision: str = "fp32"  # comma list; fp32 is always measured
    int8_all: bool = False
    backend_cost: bool = True


def log(message: str) -> None:
    typer.echo(message, err=True)


def run_benchmark(opts: FpsOptions) -> dict:
    """Measure both sides; returns the record (see the module docstring)."""
    if opts.pairs < 1 or opts.warmup < 0 or opts.block < 1 or opts.threads < 1:
        raise ValueError("--pairs, --block and --threads must be >= 1 and --warmup >= 0")
    precisions = precision_mod.parse(opts.precision, opts.device)
    load_start = report.load_average()
    commit = git_commit()  # the code measured; the lead may commit while a run goes on
    notes = [SHARED_NOTE]
    _omp_wait_policy(opts.omp_wait_policy, notes)
    random_model = None
    if opts.model is None:
        random_model = models_mod.random_model(opts.cache_dir or models_mod.default_cache_root(),
                                               opts.sea_raft_variant, opts.tiny, opts.seed, opts.rebuild, log)
        model_dir, sources = random_model.model_dir, random_model.sources
    else:
        model_dir = opts.model
        sources = None if opts.mvoformer is None else models_mod.Sources(
            opts.mvoformer, opts.sea_raft, opts.dinov3, opts.sea_raft_variant if opts.sea_raft else None)
    spec = load_model_dir(model_dir)
    reduced_cache = (opts.cache_dir or models_mod.default_cache_root()) / "reduced"
    reduced = {p: reduced_model(Path(model_dir), p.value, opts.int8_all, opts.threads, reduced_cache, log)
               for p in precisions[1:]}
    source = opts.frames or frames_mod.default_source()
    clip = frames_mod.load_clip(source, opts.warmup + opts.pairs + 1, spec.input_size, opts.seed)
    log(f"frames: {clip.name}; model: {model_dir}")

    torch_side, torch_params = None, None
    if opts.skip_torch:
        notes.append("torch side skipped (--skip-torch)")
    elif sources is None:
        notes.append("torch side skipped: --model given without --mvoformer (and --sea-raft / --dinov3), "
                     "the checkpoints it was exported from")
    else:
        torch_side, torch_params = _torch_side(sources, clip, spec.input_size, opts.threads)
    ort_side = OrtSide(model_dir, clip, opts.device, opts.threads)
    sides = {"ort": ort_side, **{precision_mod.side(p): OrtSide(d, clip, opts.device, opts.threads)
                                 for p, d in reduced.items()}}
    if torch_side is not None:
        _check_same_input(ort_side, torch_side, clip.frames[0])
        sides["torch"] = torch_side

    load_timed = report.load_average()
    steps, motions, order = measure(sides, clip.frames, opts.warmup, opts.pairs, opts.block)
    load_after = report.load_average()
    record = _record(opts, spec, clip, source, random_model, ort_side, steps, order, notes)
    if record["commit"] != commit:
        notes.append(f"the checkout moved from commit {commit} to {record['commit']} during the run; "
                     "the record names the first")
        record["commit"] = commit
    record["model"]["torch_sources"] = None if torch_side is None else sources.as_dict()
    record["machine"]["load_average"] = {"start": load_start, "timed": load_timed, "end_of_timing": load_after}
    record["parameters"] = {"torch": torch_params, "onnx_initializers": models_mod.onnx_initializer_counts(spec.graphs)}
    record["comparison"] = _compare(record, motions, torch_side is not None)
    record["precisions"] = {p.value: precision_mod.summary(p, record, report.side_summary(
        steps[precision_mod.side(p)], report.ORT_LABELS, with_overhead=True), motions, d) for p, d in reduced.items()}
    record["memory"] = {"main_process_peak_mb": peak_rss_mb(), "probes": {}}
    if opts.probes:
        record["memory"]["probes"] = _probes(model_dir, sources if torch_side is not None else None, clip, opts,
                                             spec.input_size, reduced)
    if opts.profile:
        record["profile"] = _profile(spec, clip, opts)
        record["precision_profiles"] = {p.value: _profile(load_model_dir(d), clip, opts) for p, d in reduced.items()}
    if opts.backend_cost:
        log("the back end's cost: the default model on the sample clip, --backend none against ba")
        record["backend_cost"] = backend_mod.measure(threads=opts.threads)
    return record


def _omp_wait_policy(policy: str, notes: list[str]) -> str | None:
    """OMP_WAIT_POLICY for torch's OpenMP pool, set before torch loads it.

    ``passive`` matches the ORT sessions (``session.intra_op.allow_spinning=0``). On a loaded machine the
    default (spinning) policy can cost torch orders of magnitude: a thread spins at every barrier while
    its partner is descheduled (tiny Sea-RAFT fnet: 260 ms spinning vs 2 ms passive at load 3 on 2 cores).
    """
    policy = policy.lower()
    if policy not in ("passive", "active", "unset"):
        raise ValueError(f"--omp-wait-policy must be passive, active or unset, got '{policy}'")
    if policy == "unset":
        return os.environ.get("OMP_WAIT_POLICY")
    if "torch" in sys.modules and os.environ.get("OMP_WAIT_POLICY", "").lower() != policy:
        notes.append(f"torch was imported before the benchmark started: OMP_WAIT_POLICY={policy} not applied")
        return os.environ.get("OMP_WAIT_POLICY")
    os.environ["OMP_WAIT_POLICY"] = policy.upper()
    return os.environ["OMP_WAIT_POLICY"]


def measure(sides: dict, frames, warmup: int, pairs: int, block: int):
    """Warm-up, then timed blocks ABBA over ``sides`` (name -> side; the order reverses every block).
    Returns (steps per side, motions per side, block order)."""
    motions = {name: [] for name in sides}
    for name, side in sides.items():  # frame 0 (no pair yet) and the warm-up pairs, untimed
        for frame in frames[:warmup + 1]:
            m = side.step(frame).motion
            if m is not None:
                motions[name].append(m)
    steps = {name: [] for name in sides}
    order = []
    first = warmup + 1
    for k, start in enumerate(range(first, first + pairs, block)):
        names = list(sides) if k % 2 == 0 else list(sides)[::-1]
        order.append(names)
        for name in names:
            for frame in frames[start:min(start + block, first + pairs)]:
                step = sides[name].step(frame)
                steps[name].append(step)
                motions[name].append(step.motion)
        log(f"  block {k + 1}: pairs {start}..{min(start + block, first + pairs) - 1} "
            + ", ".join(f"{n} {np.median([s.seconds for s in steps[n]]) * 1e3:.0f} ms" for n in names))
    return steps, {n: np.stack(m) for n, m in motions.items()}, order


def _torch_side(sources, clip, input_size, threads):
    """The official-style torch pipeline from the checkpoint files, and its parameter counts."""
    from benchmarks._fps_torch import OfficialTorch  # torch: imported only when the torch side runs

    log("loading the torch models from the checkpoints")
    models = models_mod.load_torch_models(sources)
    params = models_mod.torch_parameter_counts(models)
    side = OfficialTorch(models, clip, input_size, threads)
    return side, params


def _check_same_input(ort_side, torch_side, frame) -> None:
    """Both sides' preprocessing of a frame must give the same array (they share the Preprocessor class)."""
    spec = ort_side.vo.motion.spec
    a = Preprocessor(frame.shape[:2], spec.input_size, Intrinsics(*torch_side.clip.intrinsics))
    b = Preprocessor(frame.shape[:2], spec.input_size, ort_side.vo.intrinsics, ort_side.vo.distortion,
                     ort_side.vo.resize)
    if not (np.array_equal(a(frame, torch_side.clip.bgr), b(frame, ort_side.vo.bgr)) and
            np.array_equal(a.layer, b.layer)):
        raise RuntimeError("the two sides preprocess the frames differently")


def _record(opts: FpsOptions, spec, clip, source, random_model, ort_side, steps, order, notes) -> dict:
    rec = provenance()
    rec["benchmark"] = "fps"
    rec["versions"]["torch"] = sys.modules["torch"].__version__ if "torch" in sys.modules else None
    rec["source_digest"] = models_mod.source_digest()
    rec["threads"], rec["device"], rec["providers"] = opts.threads, opts.device, ort_side.providers
    graphs = spec.manifest["graphs"]
    rec["model"] = {
        "dir": str(spec.path), "random_weights": random_model is not None,
        "export_cached": None if random_model is None else random_model.cached,
        "input_size": list(spec.input_size), "configuration": spec.configuration.value,
        "flow_source": spec.flow_source.value, "sea_raft": spec.manifest.get("sea_raft"),
        "dino": {k: v for k, v in (spec.manifest.get("dino") or {}).items() if k in ("variant", "resize")} or None,
        "graphs": {g.value: {"file": p.name, "sha256": graphs[g.value]["sha256"], "bytes": p.stat().st_size}
                   for g, p in spec.graphs.items()},
        "checkpoints": spec.manifest.get("checkpoints"),
    }
    rec["frames"] = {"name": clip.name, "source": source, "count": len(clip.frames)}
    rec["design"] = {"pairs": opts.pairs, "warmup": opts.warmup, "block": opts.block, "order": order,
                     "interleaving": "blocks of --block pairs, ABBA: both sides run the same pairs, ORT first "
                                     "on even blocks and torch first on odd ones; each side's warm-up first",
                     "torch_device": "cpu", "torch_threads": opts.threads, "ort_intra_op_threads": opts.threads,
                     "torch_omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
                     "ort_allow_spinning": 0}
    rec["ort"] = report.side_summary(steps["ort"], report.ORT_LABELS, with_overhead=True)
    rec["torch"] = (report.side_summary(steps["torch"], report.TORCH_LABELS, with_overhead=False)
                    if "torch" in steps else None)
    rec["notes"] = notes
    return rec


def _compare(record: dict, motions: dict, with_torch: bool) -> dict | None:
    if not with_torch:
        return None
    from mvoformer.export.parity import parity
    from mvoformer.export.registry import PIPELINE_MOTION_TOLERANCE

    p = parity(motions["ort"], motions["torch"])
    ort, tch = record["ort"], record["torch"]
    speedup = tch["end_to_end"]["median_ms"] / ort["end_to_end"]["median_ms"]
    out = {"latency_ratio_ort_over_torch": 1.0 / speedup, "speedup_torch_over_ort": speedup,
           "speedup_p90": tch["end_to_end"]["p90_ms"] / ort["end_to_end"]["p90_ms"],
           "target_speedup": TARGET_SPEEDUP, "target_met": speedup >= TARGET_SPEEDUP,
           "parity": {"pairs": int(motions["ort"].shape[0]), **p.as_dict(), "tolerance": PIPELINE_MOTION_TOLERANCE,
                      "equal": p.within(PIPELINE_MOTION_TOLERANCE)}}
    return out


def _probes(model_dir: Path, sources, clip, opts: FpsOptions, input_size, reduced: dict) -> dict:
    """Peak RSS of one side alone, each in a child process (see the module docstring)."""
    import subprocess

    out = {}
    with tempfile.TemporaryDirectory(prefix="mvoformer-fps-") as tmp:
        frames = Path(tmp) / "frames.npz"
        clip.save(frames, min(PROBE_PAIRS + 1, len(clip.frames)))
        cmds = {precision_mod.side(p): [sys.executable, "-m", "benchmarks._fps_ort", str(d), str(frames),
                                        "--threads", str(opts.threads), "--device", opts.device]
                for p, d in {Precision.FP32: model_dir, **reduced}.items()}
        if sources is not None:
            (Path(tmp) / "sources.json").write_text(json.dumps(sources.as_dict()))
            cmds["torch"] = [sys.executable, "-m", "benchmarks._fps_torch", str(Path(tmp) / "sources.json"),
                             str(frames), "--threads", str(opts.threads), "--height", str(input_size[0]),
                             "--width", str(input_size[1])]
        for side, cmd in cmds.items():
            log(f"memory probe: {side} alone in a child process")
            done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)  # ROOT holds benchmarks/
            if done.returncode != 0:
                tail = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
                out[side] = {"error": tail}
                continue
            out[side] = json.loads(done.stdout.strip().splitlines()[-1])
    return out


def _profile(spec, clip, opts: FpsOptions) -> dict:
    log("ORT profiling (per node and operator type)")
    pre = Preprocessor(clip.frames[0].shape[:2], spec.input_size, Intrinsics(*clip.intrinsics))
    images = (pre(clip.frames[0], clip.bgr), pre(clip.frames[1], clip.bgr))
    return profile_graphs(spec, images, pre.layer, opts.threads, opts.device)


def profile_lines(profile: dict) -> str:
    """Top operator types per graph, one line each (printed after the table)."""
    lines = []
    for graph, p in profile.items():
        ops = ", ".join(f"{o['op']} {o['ms']:.0f} ms ({100 * o['share']:.0f} %)" for o in p["ops"][:6])
        lines.append(f"- {graph}: {p['run_ms']:.0f} ms per run; {ops}")
    return "\n".join(lines)


def default_json(tiny: bool) -> Path:
    return RESULTS / f"fps_{dt.date.today().isoformat()}{'_tiny' if tiny else ''}.json"


app = typer.Typer(add_completion=False, pretty_exceptions_show_locals=False,
                  help="FPS of the ORT odometry beside the official-style torch pipeline, same weights and frames.")


@app.command()
@one_line_errors
def main_command(
    model: Optional[Path] = typer.Option(None, "--model", help="A model directory (default: random weights, "
                                         "exported into the cache)."),
    mvoformer: Optional[Path] = typer.Option(None, "--mvoformer", help="With --model: the MVOFormer checkpoint "
                                             "it was exported from (for the torch side)."),
    sea_raft: Optional[Path] = typer.Option(None, "--sea-raft", help="With --model: its Sea-RAFT checkpoint."),
    dinov3: Optional[Path] = typer.Option(None, "--dinov3", help="With --model: its DINOv3 checkpoint, if separate."),
    sea_raft_variant: str = typer.Option("S", "--sea-raft-variant", help="S, M or L."),
    pairs: int = typer.Option(30, "--pairs", help="Timed pairs per side."),
    warmup: int = typer.Option(3, "--warmup", help="Untimed warm-up pairs per side."),
    block: int = typer.Option(5, "--block", help="Pairs per interleaved block."),
    threads: int = typer.Option(2, "--threads", help="torch threads = ORT intra-op threads."),
    device: str = typer.Option("cpu", "--device", help="ORT device (cpu, cuda, ...); torch runs on the CPU."),
    frames: Optional[str] = typer.Option(None, "--frames", help="A dataset folder or 'synthetic' "
                                         "(default: ../shared/data/kitti_seq1 if present)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Record path (default: "
                                            "benchmarks/results/fps_<date>.json)."),
    skip_torch: bool = typer.Option(False, "--skip-torch", help="ORT side only."),
    tiny: bool = typer.Option(False, "--tiny", help="Tiny random models at 128x160 (a smoke run)."),
    profile: bool = typer.Option(True, "--profile/--no-profile", help="ORT per-operator profile."),
    probes: bool = typer.Option(True, "--probes/--no-probes", help="Per-side peak RSS in child processes."),
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help="Export cache (default: "
                                             "~/.cache/mvoformer/fps)."),
    rebuild: bool = typer.Option(False, "--rebuild", help="Re-export even if the cache holds this version."),
    seed: int = typer.Option(0, "--seed", help="Seed of the random weights (and of synthetic frames)."),
    omp_wait_policy: str = typer.Option("passive", "--omp-wait-policy", help="torch's OpenMP threads between "
                                        "ops: passive (as the ORT sessions), active, or unset (environment)."),
    precision: str = typer.Option("fp32", "--precision", help="ORT precisions, comma list: fp32, int8 (CPU), "
                                  "fp16 (--device cuda|tensorrt); each reduced one is exported from the fp32 model."),
    int8_all: bool = typer.Option(False, "--int8-all", help="int8 in every graph (mvo-export --no-speed-check), "
                                  "not only where it measured faster on this CPU."),
    backend_cost: bool = typer.Option(True, "--backend-cost/--no-backend-cost", help="Also time the geometric back "
                                      "end on the default model (240x320, the sample clip)."),
) -> None:
    """Benchmark, print the markdown table and write the JSON record."""
    opts = FpsOptions(model, mvoformer, sea_raft, dinov3, sea_raft_variant, pairs, warmup, block, threads, device,
                      frames, skip_torch, tiny, profile, probes, cache_dir, rebuild, seed, omp_wait_policy,
                      precision, int8_all, backend_cost)
    t0 = time.perf_counter()
    record = run_benchmark(opts)
    record["wall_seconds"] = round(time.perf_counter() - t0, 1)
    record["options"] = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(opts).items()}
    record["markdown"] = report.markdown(record)
    out = json_out or default_json(tiny)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=1))
    typer.echo(record["markdown"])
    if record.get("profile"):
        typer.echo("\nORT profile (kernel time per run, top operator types):\n" + profile_lines(record["profile"]))
    if record.get("backend_cost"):
        typer.echo("\nThe geometric back end:\n" + backend_mod.markdown(record["backend_cost"]))
    typer.echo(f"\nrecord: {out}")


def main() -> None:
    app()


if __name__ == "__main__":
    sys.exit(main())
