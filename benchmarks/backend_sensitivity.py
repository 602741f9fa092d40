"""How much the back end's accuracy moves with its settings and with where a clip starts.

One back end result on one clip says little: on the accuracy benchmark's clips a small change (a setting,
starting the clip two frames later) moves a clip's ATE by a factor of two or more in either direction (the
monocular scale wanders differently). This tool runs the pipeline once per clip, keeps what the back end
receives (`RecordingStage`), and replays the back end (`BundleAdjustment`) over it for each configuration
and each start offset. It prints, per configuration: the geometric mean over offsets of each clip's ATE
after Sim(3) alignment (no ground-truth scale), their spread (max / min over offsets), the mean rotation
error per frame, the mean log ATE ratio to the first configuration measured in the same run (with its 95 %
interval from a bootstrap over clips, and how many clips went down and up: a mean inside a wide interval is
no finding), and the back end's ms per frame. With the reference (on unless ``--no-reference``) it also prints the back-end
issue's target at the same starts: the classical baseline's ATE with every step rescaled to the ground
truth's (the accuracy table's classical "GT scale" column, here per start), and per configuration the mean
log ratio of its ATE to that target (below zero: better than the target on average). The JSON record
(provenance, every run) goes to benchmarks/results/backend_sensitivity_<date>.json.

A configuration is a ``;``-separated list of `BackendConfig` fields, nested ones through their field
name: ``window=8;adjustment.prior_len=1.0;tracks.lk_window=11`` ("" is the default).

    python -m benchmarks.backend_sensitivity "" "min_survival=0.6"
    python -m benchmarks.backend_sensitivity "" "window=8" --offsets 0,3,6 --skip-shared --synthetic-sequences 2
    python -m benchmarks.backend_sensitivity "" "adjustment.max_points=1000" --clip ~/data/kitti07_turn --skip-shared
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, List, Optional

import numpy as np
import typer

from mvoformer.runtime.backend.stage import BackendConfig, BundleAdjustment
from mvoformer.runtime.datasets import detect_kind
from mvoformer.runtime.errors import one_line_errors
from mvoformer.runtime.model_dir import ModelSpec
from mvoformer.runtime.pose_chain import PoseChain, ScaleMode
from mvoformer.runtime.stage import FrameRecord, PassThrough
from mvoformer.runtime.trajectory import Trajectory

from benchmarks import _accuracy_options as opt
from benchmarks._accuracy_methods import MethodRun, run_baseline, run_network, score
from benchmarks._accuracy_sequences import SHARED_CLIPS, EvalSequence, SharedClip, load_shared, synthetic_set
from benchmarks._common import ROOT, provenance
from benchmarks.accuracy import AccuracyOptions, load_model
from benchmarks.classical import parse_size

RESULTS = ROOT / "benchmarks" / "results"


class RecordingStage(PassThrough):
    """The official chaining (``--backend none``) that also keeps every record it is given: what a back end
    would have received (with the finer tracking view a back end of ``view_scale`` asks for)."""

    def __init__(self, view_scale: float = 1.0):
        self.records: list[FrameRecord] = []
        self.view_scale = view_scale

    def push(self, record: FrameRecord):
        self.records.append(record)
        return super().push(record)


def parse_config(spec: str) -> BackendConfig:
    """``"window=8;adjustment.prior_len=1.0;shared_landmarks=false"`` -> a `BackendConfig`; ValueError naming
    an unknown field or a value that is neither a number nor true/false."""
    changes: dict[str, dict] = {}
    for item in filter(None, (part.strip() for part in spec.split(";"))):
        name, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"{item!r}: expected name=value")
        outer, _, inner = name.strip().rpartition(".")
        value = value.strip()
        if value.lower() in ("true", "false"):
            changes.setdefault(outer, {})[inner] = value.lower() == "true"
            continue
        try:
            number = float(value) if any(c in value for c in ".eE") else int(value)
        except ValueError:
            raise ValueError(f"{item!r}: {value!r} is neither a number nor true/false") from None
        changes.setdefault(outer, {})[inner] = number
    config = BackendConfig()
    for outer, fields in changes.items():
        target = getattr(config, outer, None) if outer else config
        if not dataclasses.is_dataclass(target):
            raise ValueError(f"{outer!r}: not a group of BackendConfig fields (tracks, adjustment)")
        known = {f.name for f in dataclasses.fields(target)}
        unknown = sorted(set(fields) - known)
        if unknown:
            raise ValueError(f"{', '.join(unknown)}: not a field of {type(target).__name__} "
                             f"({', '.join(sorted(known))})")
        changed = dataclasses.replace(target, **fields)
        config = dataclasses.replace(config, **{outer: changed}) if outer else changed
    return config


def record_sequence(seq: EvalSequence, spec: ModelSpec, threads: int, view: float = 1.0) -> list[FrameRecord]:
    """The pipeline once over ``seq`` (the accuracy benchmark's network method, ``--scale network``): the
    records a back end of tracking view ``view`` (`BackendConfig.view`) receives."""
    stage = RecordingStage(view)
    run_network(seq, spec, "auto", threads, stage)
    return stage.records


def restart(records: list[FrameRecord], offset: int) -> list[FrameRecord]:
    """``records[offset:]`` as a sequence of its own: the first one starts it (no pair), indices from 0."""
    chosen = records[offset:]
    return [dataclasses.replace(chosen[0], index=0, pair=None)] + [
        dataclasses.replace(r, index=i) for i, r in enumerate(chosen[1:], 1)]


def replay(records: list[FrameRecord], config: BackendConfig, offset: int = 0,
           stage: BundleAdjustment | None = None,
           after_push: Callable[[BundleAdjustment, PoseChain], None] | None = None) -> MethodRun:
    """The back end over ``records[offset:]`` (the first one starts the sequence) -> its run: trajectory,
    final motions, seconds of the back end alone. ``stage``: the back end to replay (a fresh
    `BundleAdjustment` of ``config`` unless given); ``after_push(stage, chain)``: called after each frame,
    once its final poses are chained (not timed)."""
    chosen = restart(records, offset)
    stage = stage if stage is not None else BundleAdjustment(config)
    chain, poses, motions = PoseChain(ScaleMode.NETWORK), [], []

    def take(released) -> None:
        for _, motion in released:
            poses.append(chain.pose if motion is None else chain.step(motion))
            if motion is not None:
                motions.append(motion)

    t0, hooked = time.perf_counter(), 0.0
    for record in chosen:
        take(stage.push(record))
        if after_push is not None:
            t1 = time.perf_counter()
            after_push(stage, chain)
            hooked += time.perf_counter() - t1
    take(stage.flush())
    seconds = time.perf_counter() - t0 - hooked
    trajectory = Trajectory(np.stack(poses), np.array([r.timestamp for r in chosen]), "camera")
    return MethodRun(trajectory, np.asarray(motions).reshape(-1, 6), seconds)


def reference_ate(motions: np.ndarray, timestamps: np.ndarray, gt: Trajectory, offset: int,
                  t_max_diff: float) -> float | None:
    """The issue's target at one start: the classical baseline's raw motions (N - 1, 6) chained from frame
    ``offset``, every step rescaled to the ground truth's (TartanVO), ATE after Sim(3); None where the
    evaluation has no figure."""
    chain = PoseChain(ScaleMode.NETWORK)
    poses = [chain.pose] + [chain.step(m) for m in motions[offset:]]
    run = MethodRun(Trajectory(np.stack(poses), np.asarray(timestamps)[offset:], "camera"), motions[offset:], 1.0)
    return score(run, gt, t_max_diff)[0]["ate_gt_scale_m"]


@dataclass(frozen=True)
class Summary:
    """One configuration over every clip and offset."""

    spec: str
    per_clip: dict  # clip -> {"ate": geometric mean over offsets, "spread": max / min, "rot": mean}
    log_ratio: float | None  # mean over clips and offsets of log(ATE / the first configuration's)
    ms_per_frame: float
    vs_reference: float | None = None  # mean over clips and offsets of log(ATE / the target at that start)
    interval: tuple[float, float] | None = None  # 95 % interval of log_ratio, the clips resampled
    clips_better: tuple[int, int] | None = None  # clips whose mean log ratio is below / above zero


def _geomean(values: list[float]) -> float:
    return float(np.exp(np.mean(np.log(values))))


def _log_ratios(runs: dict, other: dict | None, key: str) -> dict:
    """(clip, offset) -> log(ATE / other's ``key``) where both have a figure."""
    return {k: float(np.log(s["ate_sim3_m"] / other[k][key])) for k, s in runs.items()
            if other and k in other and s["ate_sim3_m"] and other[k][key]}


def _mean_log_ratio(runs: dict, other: dict | None, key: str) -> float | None:
    ratios = list(_log_ratios(runs, other, key).values())
    return float(np.mean(ratios)) if ratios else None


def _by_clip(ratios: dict) -> dict[str, list[float]]:
    """(clip, offset) -> value  ->  clip -> its values, in first-seen order."""
    out: dict[str, list[float]] = {}
    for (clip, _), value in ratios.items():
        out.setdefault(clip, []).append(value)
    return out


def clip_interval(ratios: dict, draws: int = 4000, seed: int = 0) -> tuple[float, float] | None:
    """95 % interval of the mean of ``ratios`` ((clip, offset) -> log ratio) by a bootstrap over clips: the
    starts of one clip share its scene and move together, so the clips are the independent units (resampling
    single runs would call a clip's luck a finding). Each draw pools the drawn clips' runs, as the mean does.
    None with fewer than two clips. Seeded: the same figures give the same interval."""
    grouped = _by_clip(ratios)
    if len(grouped) < 2:
        return None
    clips = sorted(grouped)  # a fixed order: the seeded draws pick the same clips
    sums = np.array([sum(grouped[c]) for c in clips])
    counts = np.array([len(grouped[c]) for c in clips])
    drawn = np.random.default_rng(seed).integers(0, len(grouped), (draws, len(grouped)))  # (draws, clips)
    means = sums[drawn].sum(axis=1) / counts[drawn].sum(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return float(low), float(high)


def clips_better(ratios: dict) -> tuple[int, int] | None:
    """How many clips' mean log ratio is below zero and how many above."""
    per_clip = [np.mean(v) for v in _by_clip(ratios).values()]
    return (int(sum(m < 0 for m in per_clip)), int(sum(m > 0 for m in per_clip))) if per_clip else None


def summarise(spec: str, runs: dict, baseline: dict | None, ms_per_frame: float,
              reference: dict | None = None) -> Summary:
    """``runs``: (clip, offset) -> scores; ``baseline``: the same for the first configuration;
    ``reference``: (clip, offset) -> {"ate_gt_scale_m": the target there}."""
    per_clip = {}
    for clip in dict.fromkeys(c for c, _ in runs):
        ate = [s["ate_sim3_m"] for (c, _), s in runs.items() if c == clip and s["ate_sim3_m"]]
        rot = [s["rpe_rot_deg"] for (c, _), s in runs.items() if c == clip and s["rpe_rot_deg"] is not None]
        per_clip[clip] = {"ate": _geomean(ate) if ate else None, "spread": max(ate) / min(ate) if ate else None,
                          "rot": float(np.mean(rot)) if rot else None}
    paired = _log_ratios(runs, baseline, "ate_sim3_m")
    return Summary(spec, per_clip, _mean_log_ratio(runs, baseline, "ate_sim3_m"), ms_per_frame,
                   _mean_log_ratio(runs, reference, "ate_gt_scale_m"), clip_interval(paired), clips_better(paired))


def reference_line(reference: dict) -> str:
    clips = {}
    for (clip, _), r in reference.items():
        if r["ate_gt_scale_m"]:
            clips.setdefault(clip, []).append(r["ate_gt_scale_m"])
    return "target (classical, GT-scale steps, same starts) | " + " ".join(
        f"{c}: {_geomean(v):.3f}" for c, v in clips.items())


def line(summary: Summary) -> str:
    parts = [] if summary.log_ratio is None else [f"log ATE ratio {summary.log_ratio:+.3f}"]
    if summary.interval is not None:  # only where there is a log ratio
        low, high = summary.interval
        better, worse = summary.clips_better
        parts[-1] += f" (95 % {low:+.3f} to {high:+.3f} over clips; {better} clips lower, {worse} higher)"
    parts += [] if summary.vs_reference is None else [f"to the target {summary.vs_reference:+.3f}"]
    clips = " ".join(f"{c}: {v['ate']:.3f} (x{v['spread']:.1f}) {v['rot']:.3f} deg" for c, v in
                     summary.per_clip.items() if v["ate"] is not None)
    return f"{summary.spec or 'default'}: {', '.join(parts + [f'{summary.ms_per_frame:.1f} ms/frame'])} | {clips}"


MOVING_CLIPS = tuple(c.name for c in SHARED_CLIPS if not c.static)  # the static EuRoC clip has no Sim(3) ATE
CLIPS = typer.Option([], "--clip", help="A dataset folder with ground truth (KITTI, TUM, EuRoC, TartanAir layouts) "
                     "to add; repeatable.")


def moving_clip_options(model: Path | None, synthetic_sequences: int, synthetic_frames: int, synthetic_size: str,
                        skip_shared: bool, data_root: Path, max_frames: int | None, threads: int) -> AccuracyOptions:
    """The accuracy benchmark's options for the replay tools (this one, `backend_bound`): its moving shared
    clips and its synthetic set."""
    return AccuracyOptions(model, synthetic_sequences, synthetic_frames, parse_size(synthetic_size),
                           threads=threads, skip_shared=skip_shared, data_root=data_root, datasets=MOVING_CLIPS,
                           max_frames=max_frames)


def clip_tool(name: str, run_clips: Callable[[AccuracyOptions, list[Path]], dict], summary: str) -> typer.Typer:
    """The command of a per-clip replay tool (`backend_bound`, `provisional`): the accuracy benchmark's moving
    clips and synthetic set, ``--clip`` folders, and the JSON record benchmarks/results/<name>_<date>.json.
    ``run_clips(options, clips)`` measures and returns the record; ``summary``: the command's help line."""
    tool = typer.Typer(add_completion=False, pretty_exceptions_enable=False)

    @tool.command(help=summary)
    @one_line_errors
    def command(
        model: Optional[Path] = typer.Option(None, "--model", help="A model directory (default: the bundled model)."),
        synthetic_sequences: int = opt.SYNTHETIC_SEQUENCES,
        synthetic_frames: int = opt.SYNTHETIC_FRAMES,
        synthetic_size: str = opt.SYNTHETIC_SIZE,
        skip_shared: bool = opt.SKIP_SHARED,
        data_root: Path = opt.DATA_ROOT,
        max_frames: Optional[int] = opt.MAX_FRAMES,
        clips: List[Path] = CLIPS,
        threads: int = opt.THREADS,
        json_out: Optional[Path] = typer.Option(None, "--json", help=f"Record path (default: "
                                                f"benchmarks/results/{name}_<date>.json)."),
    ) -> None:
        opts = moving_clip_options(model, synthetic_sequences, synthetic_frames, synthetic_size, skip_shared,
                                   data_root, max_frames, threads)
        record = run_clips(opts, list(clips))
        typer.echo(f"record: {write_record(record, json_out, name)}")

    return tool


def write_record(record: dict, json_out: Path | None, name: str) -> Path:
    """The JSON record to ``json_out`` or benchmarks/results/<name>_<date>.json; its path."""
    out = json_out or RESULTS / f"{name}_{dt.date.today().isoformat()}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=1) + "\n")
    return out


def sequences(opts: AccuracyOptions, clips: list[Path]) -> list[EvalSequence]:
    """The dataset folders given with --clip (their layout detected), the accuracy benchmark's shared clips
    named in ``opts.datasets``, and its synthetic set."""
    out = [load_shared(path.parent, SharedClip(path.name, detect_kind(path)), opts.max_frames) for path in clips]
    if not opts.skip_shared:
        for clip in SHARED_CLIPS:
            if clip.name in opts.datasets:
                try:
                    out.append(load_shared(opts.data_root, clip, opts.max_frames))
                except Exception as error:  # noqa: BLE001 - an absent clip is left out, said on stderr
                    typer.echo(f"{clip.name}: left out: {' '.join(str(error).split())}", err=True)
    out.extend(synthetic_set(opts.synthetic_sequences, opts.synthetic_frames, opts.synthetic_size,
                             opts.synthetic_seed))
    return out


def recorded(opts: AccuracyOptions, clips: list[Path], view: float = 1.0
             ) -> Iterator[tuple[EvalSequence, list[FrameRecord], ModelSpec]]:
    """Each of `sequences`, the records one pipeline run over it gave a back end of tracking view ``view``,
    and the model that ran (its input size for the classical baseline the replay tools compare with); the
    model loads at the first."""
    spec = load_model(opts.model)
    for seq in sequences(opts, list(clips)):
        yield seq, record_sequence(seq, spec, opts.threads, view), spec


def recording_view(configs: list[BackendConfig]) -> float:
    """The one tracking view the records of a run must carry for all of ``configs`` (those at 1 ignore it);
    ValueError where two of them ask for different finer views."""
    finer = sorted({c.view for c in configs if c.view > 1.0})
    if len(finer) > 1:
        raise ValueError(f"view: one finer tracking view per run (the records carry one), got {finer}")
    return finer[0] if finer else 1.0


def run(specs: list[str], offsets: list[int], opts: AccuracyOptions, clips: list[Path] = (),
        with_reference: bool = True) -> dict:
    configs = [(s, parse_config(s)) for s in specs]  # every spec checked before any work
    view = recording_view([c for _, c in configs])
    records, reference = {}, {}
    for seq, recs, spec in recorded(opts, clips, view):
        records[seq.name] = (recs, seq.ground_truth)
        if with_reference:
            motions = run_baseline(seq, spec.input_size).motions
            for offset in offsets:
                if offset < len(seq) - 2:
                    reference[(seq.name, offset)] = {"ate_gt_scale_m": reference_ate(
                        motions, seq.timestamps, seq.ground_truth, offset, opts.t_max_diff)}
        typer.echo(f"{seq.name}: {len(seq)} frames recorded", err=True)
    if reference:
        typer.echo(reference_line(reference))
    summaries, all_runs, baseline = [], {}, None
    for text, config in configs:
        runs, seconds, frames = {}, 0.0, 0
        for name, (recs, gt) in records.items():
            for offset in offsets:
                if offset >= len(recs) - 2:
                    continue
                replayed = replay(recs, config, offset)
                values = score(replayed, gt, opts.t_max_diff)[0]
                runs[(name, offset)] = {k: values[k] for k in ("ate_sim3_m", "rpe_rot_deg")}
                seconds, frames = seconds + replayed.seconds, frames + len(replayed.trajectory)
        summary = summarise(text, runs, baseline, 1e3 * seconds / max(frames, 1), reference or None)
        baseline = baseline or runs
        summaries.append(summary)
        all_runs[text] = {f"{c}@{o}": s for (c, o), s in runs.items()}
        typer.echo(line(summary))
    return {**provenance(), "benchmark": "backend_sensitivity", "offsets": offsets,
            "summaries": [dataclasses.asdict(s) for s in summaries], "runs": all_runs,
            "reference": {f"{c}@{o}": r for (c, o), r in reference.items()}}


app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)


@app.command()
@one_line_errors
def main_command(
    specs: List[str] = typer.Argument(..., help="Back end configurations (\"\" is the default); the first is "
                                      "the baseline of the ratios."),
    offsets: str = typer.Option("0,3,6", "--offsets", help="Comma list of start frames for each clip."),
    model: Optional[Path] = typer.Option(None, "--model", help="A model directory (default: the bundled model)."),
    synthetic_sequences: int = opt.SYNTHETIC_SEQUENCES,
    synthetic_frames: int = opt.SYNTHETIC_FRAMES,
    synthetic_size: str = opt.SYNTHETIC_SIZE,
    skip_shared: bool = opt.SKIP_SHARED,
    data_root: Path = opt.DATA_ROOT,
    max_frames: Optional[int] = opt.MAX_FRAMES,
    clips: List[Path] = CLIPS,
    threads: int = opt.THREADS,
    with_reference: bool = typer.Option(True, "--reference/--no-reference", help="Also measure the target at "
                                        "the same starts (the classical baseline with GT-scale steps)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Record path (default: "
                                            "benchmarks/results/backend_sensitivity_<date>.json)."),
) -> None:
    """Replay the back end under each configuration at each offset; print one line per configuration."""
    try:
        starts = [int(x) for x in offsets.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"--offsets {offsets!r}: expected a comma list of frame numbers") from None
    if not starts or min(starts) < 0:
        raise ValueError(f"--offsets {offsets!r}: expected frame numbers >= 0")
    opts = moving_clip_options(model, synthetic_sequences, synthetic_frames, synthetic_size, skip_shared, data_root,
                               max_frames, threads)
    record = run(specs, starts, opts, clips, with_reference)
    typer.echo(f"record: {write_record(record, json_out, 'backend_sensitivity')}")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
