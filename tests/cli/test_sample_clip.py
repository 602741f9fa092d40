"""The README's headline command on the bundled sample clip with the bundled default model (torch-free).

The trajectory and motions of the sample are pinned byte for byte: the sha256 of their data lines (header
lines name machine-specific paths) as recorded before the runtime was restructured.
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "benchmarks" / "sample"
TRAJECTORY_SHA256 = "ac00c68aae5e7e147f0dffee890438587073d86da36e02101c34284405aa5550"
MOTIONS_SHA256 = "4170f6fb8b6da5ec6d26506a7be1fcf26c2809f227574fa98657f6efadeb0fe3"


def data_sha256(path: Path) -> str:
    lines = [line + "\n" for line in path.read_text().splitlines() if not line.startswith("#")]
    return hashlib.sha256("".join(lines).encode()).hexdigest()


def test_headline_command_in_process(tmp_path, mvo_run):
    out, motions = tmp_path / "clip_traj.txt", tmp_path / "clip_motions.txt"
    result = mvo_run(SAMPLE / "clip.mp4", "--intrinsics", SAMPLE / "intrinsics.txt", "--gt",
                     SAMPLE / "groundtruth_tum.txt", "-o", out, "--motions", motions)
    assert result.exit_code == 0, (result.stdout, result.stderr)
    assert data_sha256(out) == TRAJECTORY_SHA256
    assert data_sha256(motions) == MOTIONS_SHA256
    assert "frames:        80 tracked, 79 motions, 0 corrupt frames skipped" in result.stdout
    assert "evaluation:    ATE rmse 0.9233 m after Sim(3) alignment (scale 1.5519), 80 poses matched" in result.stdout


def test_headline_command_as_a_process(tmp_path):
    """``mvo-run`` as installed (the console script beside this interpreter), writing ./clip_traj.txt."""
    script = Path(sys.executable).parent / "mvo-run"
    command = [str(script)] if script.is_file() else [shutil.which("mvo-run") or "mvo-run"]
    done = subprocess.run([*command, str(SAMPLE / "clip.mp4"), "--intrinsics", str(SAMPLE / "intrinsics.txt"),
                           "--gt", str(SAMPLE / "groundtruth_tum.txt")], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert data_sha256(tmp_path / "clip_traj.txt") == TRAJECTORY_SHA256
    assert "ATE (m)               0.923256" in done.stdout and done.stderr == ""
