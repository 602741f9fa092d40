"""An exported fp32 model directory -> the same model with reduced-precision graphs (``mvo-export --precision``).

Per graph of the fp32 directory, on the calibration frames (``export.calibration``):

- int8: each candidate of ``precision_plan.INT8_CANDIDATES`` is quantised (``export.int8``), compared with
  the fp32 graph and, with ``speed_check``, timed against it on this CPU (``export.graph_speed``). The
  fastest candidate within ``registry.REDUCED_TOLERANCES`` that is at least ``MIN_SPEEDUP`` faster is
  kept (faster in every round of the timing); where none is, the graph stays fp32 and the manifest says why. Without ``speed_check`` (a model
  for another CPU, one with VNNI or AMX) the most quantised candidate within tolerance is kept.
- fp16: the graph is converted (``export.fp16``) and its deviation measured through the fp16 emulation;
  beyond tolerance the export fails (fp16 is for GPUs: its speed cannot be measured here).

Then the whole chain of the new graphs runs over the calibration pairs and its motions are compared with
the fp32 chain's (``reduction.end_to_end`` in the manifest). Each graph's manifest entry records its
precision, what was tried and measured, and the sha256 of the fp32 graph it came from; ``reduction``
records the calibration frames, the scheme and the CPU (model and speed flags) that measured it.
The directory is written in a staging folder beside ``out`` and moved in at the end.
"""

from __future__ import annotations

import dataclasses
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnx

from mvoformer.export import fp16, int8, onnx_io
from mvoformer.export import manifest as mf
from mvoformer.export.calibration import DEFAULT_PAIRS, CalibrationSet, calibrate
from mvoformer.export.exporter import ExportError, check_output_dir, install_model_dir
from mvoformer.export.graph_speed import Speed, compare
from mvoformer.export.parity import Parity, parity, rotation_difference_deg
from mvoformer.export.precision_plan import FP16_KEEP_OPS, INT8_CANDIDATES, MIN_SPEEDUP
from mvoformer.export.registry import REDUCED_PIPELINE_TOLERANCE, REDUCED_TOLERANCES
from mvoformer.runtime.contract import Graph
from mvoformer.runtime.machine import cpu_flags, cpu_model
from mvoformer.runtime.model_dir import ModelSpec, load_model_dir, sha256_file
from mvoformer.runtime.precision import Precision
from mvoformer.runtime.providers import Device, create_session

FP16_SCHEME = ("onnxruntime.transformers.float16, float32 inputs and outputs; fp32 kept for "
               f"{', '.join(FP16_KEEP_OPS)} and the coordinate paths of every gather; deviation measured by "
               "fp16 emulation on the CPU (fp16 storage between operators, fp32 arithmetic)")


@dataclass(frozen=True)
class Candidate:
    """One int8 try of a graph."""

    ops: tuple[str, ...]
    deviation: dict[str, Parity]  # per output, over the calibration samples
    within: bool  # every output within REDUCED_TOLERANCES
    speed: Speed | None  # None without the speed check

    def record(self) -> dict:
        return {"ops": list(self.ops), "deviation": {k: p.as_dict() for k, p in self.deviation.items()},
                "within_tolerance": self.within, "speed": None if self.speed is None else self.speed.as_dict()}


@dataclass(frozen=True)
class ReducedGraph:
    graph: Graph
    precision: Precision  # what the directory holds for it
    record: dict  # its manifest ``precision`` entry


@dataclass(frozen=True)
class ReduceReport:
    graphs: list[ReducedGraph]
    reduction: dict  # the manifest's ``reduction`` entry


def reduce_model_dir(source: str | Path, out: str | Path, precision: Precision | str,
                     calibration: str | Path | None = None, pairs: int = DEFAULT_PAIRS, threads: int | None = None,
                     speed_check: bool = True, force: bool = False,
                     progress: Callable[[ReducedGraph], None] | None = None) -> ReduceReport:
    """Write ``out``: the model of the fp32 directory ``source`` at ``precision`` (see the module docstring)."""
    precision = Precision(precision)
    source, out = Path(source), Path(out)
    if precision is Precision.FP32:
        raise ExportError("--precision fp32 is the export itself: nothing to reduce")
    spec = load_model_dir(source)
    reduced = sorted(g.value for g, p in spec.precisions.items() if p is not Precision.FP32)
    if reduced:
        raise ExportError(f"{source} is not an fp32 model ({', '.join(reduced)} already reduced)")
    if out.resolve() == source.resolve():
        raise ExportError(f"--out {out} is the fp32 model itself: write the reduced model elsewhere")
    check_output_dir(out, force)
    cal = calibrate(spec, calibration, pairs, threads)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        with tempfile.TemporaryDirectory(prefix="mvoformer-reduce-") as tmp:
            work = Path(tmp)
            results, evaluated = [], {}
            for graph, path in spec.graphs.items():
                result, evaluated[graph] = _reduce_graph(spec, graph, precision, cal, staging, work, threads,
                                                         speed_check)
                results.append(result)
                if progress is not None:
                    progress(result)
            reduction = {"precision": precision.value,
                         "scheme": int8.SCHEME if precision is Precision.INT8 else FP16_SCHEME,
                         "calibration": cal.source, "speed_check": speed_check and precision is Precision.INT8,
                         "end_to_end": _end_to_end(spec, evaluated, cal, threads, precision),
                         "machine": {"cpu_model": cpu_model(), "cpu_flags": cpu_flags(), "threads": threads},
                         "source_model": {"dir": str(source), "graphs": {g.value: spec.manifest["graphs"][g.value]["sha256"]
                                                                          for g in spec.graphs}}}
        entries = {r.graph.value: _entry(spec, r, staging) for r in results}
        mf.write_manifest(staging, mf.facts_of(spec.manifest), entries, reduction)
        install_model_dir(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return ReduceReport(results, reduction)


def _reduce_graph(spec: ModelSpec, graph: Graph, precision: Precision, cal: CalibrationSet, staging: Path,
                  work: Path, threads: int | None, speed_check: bool) -> tuple[ReducedGraph, Path]:
    """Write the graph's file into ``staging``; returns its outcome and the file that computes its numbers
    on the CPU (the fp16 emulation for fp16, else the file itself)."""
    path = spec.graphs[graph]
    target = staging / path.name
    if precision is Precision.FP16:
        model = fp16.to_fp16(onnx.load(str(path)), FP16_KEEP_OPS)
        emulated = work / f"{graph.value}.emulated.onnx"
        onnx_io.save(fp16.emulate(model), emulated)
        deviation = _deviation(emulated, graph, cal, threads)
        beyond = {k: p for k, p in deviation.items() if not p.within(REDUCED_TOLERANCES[(precision, graph, k)])}
        if beyond:
            name, p = next(iter(beyond.items()))
            raise ExportError(f"{path.name} in fp16: output '{name}' deviates from fp32 by {p.describe()} > "
                              f"tolerance {REDUCED_TOLERANCES[(precision, graph, name)]:g} on the calibration frames")
        _save(model, path, target, precision)
        record = {"numerics": precision.value, "kept_fp32_ops": list(FP16_KEEP_OPS),
                  "deviation": {k: p.as_dict() for k, p in deviation.items()}}
        return ReducedGraph(graph, precision, record), emulated
    candidates = []
    for ops in INT8_CANDIDATES[graph]:
        trial = work / f"{graph.value}.{'_'.join(ops)}.onnx"
        int8.quantize(path, trial, cal.feeds[graph], ops)
        deviation = _deviation(trial, graph, cal, threads)
        within = all(p.within(REDUCED_TOLERANCES[(precision, graph, k)]) for k, p in deviation.items())
        speed = compare(path, trial, cal.feeds[graph][0], threads) if speed_check and within else None
        candidates.append((Candidate(ops, deviation, within, speed), trial))
    chosen = _choose(candidates, speed_check)
    tried = [c.record() for c, _ in candidates]
    if chosen is None:
        shutil.copyfile(path, target)
        record = {"numerics": Precision.FP32.value, "int8_candidates": tried,
                  "why": f"no int8 candidate within tolerance was at least {MIN_SPEEDUP}x faster on this CPU in every round"}
        return ReducedGraph(graph, Precision.FP32, record), path
    candidate, trial = chosen
    _save(onnx.load(str(trial)), path, target, precision)
    record = {"numerics": precision.value, "quantised_ops": list(candidate.ops),
              "deviation": {k: p.as_dict() for k, p in candidate.deviation.items()},
              "speed": None if candidate.speed is None else candidate.speed.as_dict(), "int8_candidates": tried}
    return ReducedGraph(graph, precision, record), trial


def _choose(candidates: list, speed_check: bool):
    """The kept (Candidate, file): the fastest within tolerance and MIN_SPEEDUP, or without the speed check
    the most quantised within tolerance; None when there is none."""
    within = [c for c in candidates if c[0].within]
    if not speed_check:
        return within[-1] if within else None
    fast = [c for c in within if c[0].speed.speedup >= MIN_SPEEDUP and c[0].speed.consistent]
    return max(fast, key=lambda c: c[0].speed.speedup) if fast else None


def _deviation(path: Path, graph: Graph, cal: CalibrationSet, threads: int | None) -> dict[str, Parity]:
    """Every output of the graph ``path`` against the fp32 graph's, over every calibration sample."""
    session = create_session(path, Device.CPU, threads)
    names = [o.name for o in session.get_outputs()]
    actual = [session.run(names, feeds) for feeds in cal.feeds[graph]]
    return {name: parity(np.stack([a[i] for a in actual]), np.stack([e[name] for e in cal.outputs[graph]]))
            for i, name in enumerate(names)}


def _end_to_end(spec: ModelSpec, evaluated: dict[Graph, Path], cal: CalibrationSet, threads: int | None,
                precision: Precision) -> dict:
    """The calibration pairs through the chain of reduced graphs: motions against the fp32 chain's."""
    numbers = dataclasses.replace(spec, graphs=evaluated, precisions={g: Precision.FP32 for g in evaluated})
    folder = cal.source["folder"]
    chained = calibrate(numbers, folder, len(cal.source["pairs"]), threads)
    got = np.concatenate([o["motion"] for o in chained.outputs[Graph.POSE_NETWORK]])  # (P, 6)
    want = np.concatenate([o["motion"] for o in cal.outputs[Graph.POSE_NETWORK]])
    rotation = rotation_difference_deg(got, want)
    motion = parity(got, want)
    tolerance = REDUCED_PIPELINE_TOLERANCE[precision]
    return {"pairs": int(len(got)), "motion": motion.as_dict(), "tolerance": tolerance,
            "within_tolerance": motion.within(tolerance),
            "translation": parity(got[:, :3], want[:, :3]).as_dict(),
            "rotation": parity(got[:, 3:], want[:, 3:]).as_dict(),
            "rotation_difference_deg": {"max": float(rotation.max()), "mean": float(rotation.mean())}}


def _save(model: onnx.ModelProto, fp32: Path, target: Path, precision: Precision) -> None:
    """``model`` with the fp32 graph's metadata, its precision named."""
    props = onnx_io.read_metadata(fp32)
    props["precision"] = precision.value
    onnx_io.set_metadata(model, props)
    onnx_io.save(model, target)


def _entry(spec: ModelSpec, result: ReducedGraph, staging: Path) -> dict:
    fp32 = spec.manifest["graphs"][result.graph.value]
    path = staging / spec.graphs[result.graph].name
    record = {**result.record, "fp32_sha256": fp32["sha256"]}
    return mf.graph_entry(path.name, sha256_file(path), fp32["inputs"], fp32["outputs"], record)


def describe(result: ReducedGraph) -> str:
    """One line per graph for the CLI."""
    r = result.record
    if result.precision is Precision.FP32:
        best = max((c for c in r["int8_candidates"] if c["speed"]), default=None,
                   key=lambda c: c["speed"]["speedup_cpu_time"])
        speed = "" if best is None else f", best int8 {best['speed']['speedup_cpu_time']:.2f}x ({'+'.join(best['ops'])})"
        return f"{result.graph.value}: kept fp32 ({r['why']}{speed})"
    dev = "; ".join(f"{k} rel {v['rel']:.2g}" for k, v in r["deviation"].items())
    speed = "" if not r.get("speed") else f", {r['speed']['speedup_cpu_time']:.2f}x fp32's speed"
    ops = f" ({'+'.join(r['quantised_ops'])})" if "quantised_ops" in r else ""
    return f"{result.graph.value}: {result.precision.value}{ops}, {dev}{speed}"

