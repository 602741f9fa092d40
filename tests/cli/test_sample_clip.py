"""The README's headline command on the bundled sample clip with the bundled default model (torch-free).

With ``--backend none`` the trajectory and motions are pinned byte for byte on the CPUs that recorded them:
the sha256 of their data lines (header lines name machine-specific paths), first recorded before the runtime
was restructured. onnxruntime and OpenCV choose their kernels by instruction set, so another CPU changes the
last printed digits (an AVX-512 machine did at stop 25; the figures agree to 6 digits): on every CPU the
numbers are checked against the data lines in tests/cli/data to a tolerance far below anything the
evaluation shows. With the back end (the default) the raw motions are the network's, as with ``none``, and
the trajectory is checked by its error: bundle adjustment amplifies those last-bit differences.
"""

from __future__ import annotations

import hashlib
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "benchmarks" / "sample"
DATA = Path(__file__).resolve().parent / "data"  # --backend none's data lines on the AVX-512 machine below
PINNED = {  # trajectory sha256 -> motions sha256, on the CPU that recorded them
    # AMD EPYC, AVX2, no VNNI/AMX (stop 3)
    "ac00c68aae5e7e147f0dffee890438587073d86da36e02101c34284405aa5550":
        "4170f6fb8b6da5ec6d26506a7be1fcf26c2809f227574fa98657f6efadeb0fe3",
    # AMD EPYC, AVX-512 with VNNI and BF16 (stop 25): the files in DATA
    "15675b65e6d929fd107d667123d085de0220269db0c003464ca71a2d27f56f2a":
        "02bccd68ca037ee952c03c260340766b41257b3ab85901ff1a2cf07df07dd047",
}
RAW_ATE = 0.9233  # m, the official chaining (--backend none) on the sample
BA_ATE_BOUND = 0.5  # m: measured 0.130 on a 93 m path; the raw chain's is 0.923


def data_sha256(path: Path) -> str:
    lines = [line + "\n" for line in path.read_text().splitlines() if not line.startswith("#")]
    return hashlib.sha256("".join(lines).encode()).hexdigest()


def numbers(path: Path) -> np.ndarray:
    return np.loadtxt([line for line in path.read_text().splitlines() if not line.startswith("#")], ndmin=2)


def check_motions(motions: Path, trajectory_sha: str | None = None) -> None:
    """The network's raw motions: the pinned bytes where the trajectory's are known, and on any CPU the
    numbers (relative 1e-5: kernels differ in the last bits, the file keeps 10 digits)."""
    if trajectory_sha in PINNED:
        assert data_sha256(motions) == PINNED[trajectory_sha]
    got, want = numbers(motions), numbers(DATA / "sample_motions.txt")
    assert got.shape == want.shape == (79, 6)
    assert np.allclose(got, want, rtol=1e-5, atol=1e-9)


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
    sha = data_sha256(out)
    check_motions(motions, sha)
    got, want = numbers(out), numbers(DATA / "sample_none_trajectory.txt")
    assert got.shape == want.shape == (80, 8)
    assert np.array_equal(got[:, 0], want[:, 0])  # the timestamps exactly
    assert np.allclose(got[:, 1:], want[:, 1:], rtol=1e-5, atol=1e-6)  # m and quaternions, over a 93 m path
    assert ate(result.stdout) == 0.923256 and "alignment:     sim3, scale 1.551858" in result.stdout


def test_headline_command_with_the_back_end(tmp_path, mvo_run):
    result, out, motions = headline(mvo_run, tmp_path)
    check_motions(motions)  # --motions: always the network's raw motions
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
