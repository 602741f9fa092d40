"""A model directory at a reduced precision for the benchmarks: ``mvo-export --from-model`` in a child
process (the benchmark's own process stays torch-free and its peak RSS its own), cached.

The cache entry is named by the fp32 graphs' hashes and kept while they are the ones it was made from,
so a re-exported model is reduced again. ``every_graph``: int8 in every graph (``--no-speed-check``: the
model a CPU with VNNI or AMX would get); else the graphs that measured faster than fp32 on this CPU.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path


class ReducedModelError(ValueError):
    """mvo-export could not reduce the model; one line."""


def reduced_model(model_dir: Path, precision: str, every_graph: bool, threads: int, cache_root: Path,
                  log=print) -> Path:
    """The directory of ``model_dir`` at ``precision`` under ``cache_root`` (made unless cached)."""
    fp32 = {g: e["sha256"] for g, e in json.loads((Path(model_dir) / "manifest.json").read_text())["graphs"].items()}
    key = hashlib.sha256(json.dumps(fp32, sort_keys=True).encode()).hexdigest()[:12]
    out = Path(cache_root) / f"{Path(model_dir).name}-{key}-{precision}{'-all' if every_graph else ''}"
    manifest = out / "manifest.json"
    if manifest.is_file() and json.loads(manifest.read_text()).get("reduction", {}).get(
            "source_model", {}).get("graphs") == fp32:
        return out
    log(f"reducing {model_dir} to {precision} (mvo-export --from-model in a child process)")
    cmd = [sys.executable, "-m", "mvoformer.cli.export", "--from-model", str(model_dir), "--precision", precision,
           "--out", str(out), "--force", "--threads", str(threads)]
    if every_graph:
        cmd.append("--no-speed-check")
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["(no output)"]
        raise ReducedModelError(f"mvo-export --precision {precision} failed ({done.returncode}): {tail[0]}")
    return out
