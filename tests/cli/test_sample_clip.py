"""The README's headline command on the bundled sample clip with the bundled default model (torch-free).

With ``--backend none`` the trajectory and motions are pinned byte for byte: the sha256 of their data lines
(header lines name machine-specific paths), as recorded before the runtime was restructured. With the back
end (the default) the raw motions are the same bytes, and the trajectory is checked by its error: bundle
adjustment amplifies last-bit differences between CPUs' kernels, so its bytes are not pinned across machines.
"""

from __future__ import annotations

import hashlib
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "benchmarks" / "sample"
TRAJECTORY_SHA256 = "ac00c68aae5e7e147f0dffee890438587073d86da36e02101c34284405aa5550"
MOTIONS_SHA256 = "4170f6fb8b6da5ec6d26506a7be1fcf26c2809f227574fa98657f6efadeb0fe3"
RAW_ATE = 0.9233  # m, the official chaining (--backend none) on the sample
BA_ATE_BOUND = 0.5  # m: measured 0.130 on a 93 m path; the raw chain's is 0.923


def data_sha256(path: Path) -> str:
    lines = [line + "\n" for line in path.read_text().splitlines() if not line.startswith("#")]
    return hashlib.sha256("".join(lines).encode()).hexdigest()


def ate(stdout: str) -> float:
    return float(re.search(r"^ATE \(m\) +(\d+\.\d+)", stdout, flags=re.M).group(1))


def headline(mvo_run, tmp_path, *extra):
    out, motions = tmp_path / "clip_traj.txt", tmp_path / "clip_motions.txt"
    result = mvo_run(SAMPLE / "clip.mp4", "--intrinsics", SAMPLE / "intrinsics.txt", "--gt",
                     SAMPLE / "groundtruth_tum.txt", "-o", out, "--motions", motions, *extra)
    assert result.exit_code == 0, (result.stdout, result.stderr)
    assert "frames:        80 tracked, 79 motions, 0 corrupt frames skipped" in result.stdout
    return result, out, motions


def test_official_chaining_is_pinned(tmp_path, mvo_run):
    result, out, motions = headline(mvo_run, tmp_path, "--backend", "none")
    assert data_sha256(out) == TRAJECTORY_SHA256
    assert data_sha256(motions) == MOTIONS_SHA256
    assert ate(result.stdout) == 0.923256 and "alignment:     sim3, scale 1.551858" in result.stdout


def test_headline_command_with_the_back_end(tmp_path, mvo_run):
    result, out, motions = headline(mvo_run, tmp_path)
    assert data_sha256(motions) == MOTIONS_SHA256  # --motions: always the network's raw motions
    assert "# backend: ba: sliding-window bundle adjustment" in out.read_text()
    assert ate(result.stdout) < BA_ATE_BOUND < RAW_ATE
    second = tmp_path / "again"
    second.mkdir()
    _, out2, _ = headline(mvo_run, second)
    assert out2.read_text() == out.read_text()  # deterministic on one machine


def test_headline_command_as_a_process(tmp_path):
    """``mvo-run`` as installed (the console script beside this interpreter), writing ./clip_traj.txt."""
    script = Path(sys.executable).parent / "mvo-run"
    command = [str(script)] if script.is_file() else [shutil.which("mvo-run") or "mvo-run"]
    done = subprocess.run([*command, str(SAMPLE / "clip.mp4"), "--intrinsics", str(SAMPLE / "intrinsics.txt"),
                           "--gt", str(SAMPLE / "groundtruth_tum.txt")], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "clip_traj.txt").is_file() and done.stderr == ""
    assert ate(done.stdout) < BA_ATE_BOUND
