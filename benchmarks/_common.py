"""What every benchmark record carries: date, machine, commit and versions (docs/design.md, "Benchmarks").

The runtime's dependencies only (numpy, OpenCV, onnxruntime), so the benchmarks run where the runtime does.
"""

from __future__ import annotations

import datetime as dt
import os
import platform
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import onnxruntime

from mvoformer.runtime.machine import cpu_flags, cpu_model
from mvoformer.runtime.version import package_version

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "benchmarks" / "sample"  # the bundled clip, its intrinsics and ground truth
SHARED_DATA = ROOT.parent / "shared" / "data"  # the shared real clips, beside the checkout


def git_commit(root: Path = ROOT) -> str | None:
    """The checked-out commit, read from ``.git`` files (no git process: the tree is shared)."""
    git = root / ".git"
    try:
        if git.is_file():  # a worktree: "gitdir: <path>"
            git = Path(git.read_text().split(":", 1)[1].strip())
        head = (git / "HEAD").read_text().strip()
        if not head.startswith("ref:"):
            return head
        ref = head.split(":", 1)[1].strip()
        if (git / "commondir").is_file():  # a worktree's branches live in the main repository's folder
            git = (git / (git / "commondir").read_text().strip()).resolve()
        if (git / ref).is_file():
            return (git / ref).read_text().strip()
        packed = git / "packed-refs"
        if packed.is_file():
            for line in packed.read_text().splitlines():
                if line.endswith(" " + ref):
                    return line.split()[0]
    except (OSError, IndexError):
        pass
    return None


def gpu_model() -> str | None:
    """The first NVIDIA GPU's name, or None where there is none (or no nvidia-smi)."""
    if shutil.which("nvidia-smi") is None:
        return None
    try:
        out = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"], capture_output=True,
                             text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip().splitlines()[0] if out.returncode == 0 and out.stdout.strip() else None


def provenance() -> dict:
    """Date, machine, commit and the runtime's versions of a benchmark record (every record carries them);
    a benchmark adds what else it depends on (torch)."""
    return {
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "machine": {"host": platform.node(), "platform": platform.platform(), "processor": platform.processor(),
                    "cpus": os.cpu_count(), "cpu_model": cpu_model(), "cpu_flags": cpu_flags(), "gpu_model": gpu_model(),
                    "machine": platform.machine()},
        "commit": git_commit(),
        "versions": {"python": platform.python_version(), "numpy": np.__version__, "opencv": cv2.__version__,
                     "onnxruntime": onnxruntime.__version__, "mvoformer": package_version()},
    }
