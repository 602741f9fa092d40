"""mvo-batch's exit codes: 2 and one line for bad input (nothing written), 130 for Ctrl-C with every
finished sequence kept."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import cv2
import pytest

from tests.support.batch_runs import SAMPLE, statuses


@pytest.mark.parametrize("args,message", [
    (["gone.mp4"], "error: input not found: gone.mp4"),
    (["clip.mp4", "--engine", "local", "--address", "auto"], "error: --address needs --engine ray"),
    (["clip.mp4", "--model", "nomodel"], "error: model directory not found: "),
])
def test_bad_input_is_one_line_and_exit_2(mvo_batch, tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "clip.mp4").write_bytes(b"")
    result = mvo_batch(*args, "--out", "out")
    assert result.exit_code == 2
    assert result.stderr.startswith(message) and result.stderr.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_ctrl_c_keeps_every_finished_sequence(clips, tmp_path):
    """A 6-frame image folder, then the 80-frame clip: Ctrl-C once the first is written stops the second;
    the first stays complete, the second leaves nothing, the report says which is which."""
    frames = tmp_path / "short"
    frames.mkdir()
    cap = cv2.VideoCapture(str(SAMPLE / "clip.mp4"))
    for i in range(6):
        cv2.imwrite(str(frames / f"{i:06d}.png"), cap.read()[1])
    cap.release()
    out = tmp_path / "out"
    command = [sys.executable, "-m", "mvoformer.cli.batch", str(frames), str(clips / "a.mp4"), "--out", str(out),
               "--intrinsics", str(SAMPLE / "intrinsics.txt"), "--engine", "local", "--threads", "1"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / "short").exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert "interrupted: every finished sequence is in the output folder" in stderr
    assert statuses(out) == {"short": "done", "a": "interrupted"}
    assert sorted(p.name for p in out.iterdir()) == ["report.json", "short"]
    assert "a         interrupted: stopped by Ctrl-C, a rerun does it" in stdout


def test_an_address_where_nothing_answers_is_one_line(mvo_batch, tmp_path, monkeypatch):
    """Ray itself would retry for ever."""
    pytest.importorskip("ray")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "clip.mp4").write_bytes(b"")
    for address in ("127.0.0.1:1", "ray://127.0.0.1:1"):
        result = mvo_batch("clip.mp4", "--out", "out", "--address", address)
        assert result.exit_code == 2
        assert result.stderr == f"error: --address {address}: nothing answers at 127.0.0.1:1 (Connection refused)\n"


def test_a_track_view_no_run_can_use_fails_the_batch_up_front(mvo_batch, tmp_path, monkeypatch):
    """Checked once before any sequence starts (or any output folder is made), as mvo-run checks it."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "clip.mp4").write_bytes(b"")
    result = mvo_batch("clip.mp4", "--out", "out", "--engine", "local", "--track-view", "2", "--backend", "none")
    assert result.exit_code == 2
    assert result.stderr == "error: --track-view sets where the back end tracks points: it needs --backend ba\n"
    assert not (tmp_path / "out").exists()
