"""Is a reduced graph faster than its fp32 graph on this CPU? Both timed on the same inputs, interleaved.

Rounds alternate the order (fp32 first, then the reduced graph first, ...) so that load that comes and
goes on a shared machine hits both. Each run is timed by the wall clock and by the process's CPU time:
on a machine that other processes share the wall clock also counts the time our threads wait for a core,
the CPU time only the work (the sessions do not spin), so the decision reads the CPU time. A speed-up
counts only if every round shows it: the median of the per-round ratios, and their minimum above 1.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mvoformer.runtime.providers import Device, create_session


@dataclass(frozen=True)
class Speed:
    fp32_ms: float  # median wall time per run
    reduced_ms: float
    fp32_cpu_ms: float  # median process CPU time per run
    reduced_cpu_ms: float
    round_ratios: tuple[float, ...]  # fp32 CPU time over the reduced graph's, per round (medians of its runs)
    runs: int  # per graph

    @property
    def speedup(self) -> float:
        """The median per-round ratio: > 1 when the reduced graph does less work."""
        return float(np.median(self.round_ratios))

    @property
    def consistent(self) -> bool:
        """Every round found the reduced graph faster."""
        return min(self.round_ratios) > 1.0

    def as_dict(self) -> dict:
        return {"fp32_ms": round(self.fp32_ms, 2), "reduced_ms": round(self.reduced_ms, 2),
                "fp32_cpu_ms": round(self.fp32_cpu_ms, 2), "reduced_cpu_ms": round(self.reduced_cpu_ms, 2),
                "speedup_cpu_time": round(self.speedup, 3), "speedup_wall": round(self.fp32_ms / self.reduced_ms, 3),
                "round_ratios": [round(r, 3) for r in self.round_ratios], "consistent": self.consistent,
                "runs": self.runs}


def compare(fp32: Path, reduced: Path, feeds: dict[str, np.ndarray], threads: int | None, rounds: int = 4,
            runs: int = 3) -> Speed:
    """``rounds`` x ``runs`` runs of each graph on ``feeds`` after one untimed run each."""
    sessions = [create_session(fp32, Device.CPU, threads), create_session(reduced, Device.CPU, threads)]
    wall: list[list[float]] = [[], []]
    cpu: list[list[list[float]]] = [[], []]  # [graph][round][run]
    for s in sessions:
        s.run(None, feeds)
    for r in range(rounds):
        for k in ((0, 1) if r % 2 == 0 else (1, 0)):
            cpu[k].append([])
            for _ in range(runs):
                t0, c0 = time.perf_counter(), time.process_time()
                sessions[k].run(None, feeds)
                wall[k].append(time.perf_counter() - t0)
                cpu[k][-1].append(time.process_time() - c0)
    ratios = tuple(float(np.median(a) / np.median(b)) for a, b in zip(*cpu))
    med = [float(np.median(v)) * 1e3 for v in (*wall, np.ravel(cpu[0]), np.ravel(cpu[1]))]
    return Speed(med[0], med[1], med[2], med[3], ratios, rounds * runs)
