"""mvo-run's live input, viewer recording, figures, JSON record, quiet mode and video, end to end on the
bundled model: the sample clip, and a stream this test serves itself on 127.0.0.1."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from mvoformer.runtime.frames import FrameSource
from mvoformer.runtime.trajectory import read_tum

from tests.support.mjpeg import mjpeg_stream

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "benchmarks" / "sample"
K = str(SAMPLE / "intrinsics.txt")
CLIP, GT = str(SAMPLE / "clip.mp4"), str(SAMPLE / "groundtruth_tum.txt")


def ok(result):
    assert result.exit_code == 0, (result.stdout, result.stderr)
    return result


def test_a_live_stream_gives_poses_on_the_wall_clock(tmp_path, mvo_run):
    frames = [f.image for f in FrameSource(CLIP)]
    out = tmp_path / "live.txt"
    with mjpeg_stream(frames, fps=15, count=400) as url:
        t0 = time.time()
        result = ok(mvo_run(url, "--intrinsics", K, "--max-frames", "12", "-o", out, "--backend", "none"))
    traj = read_tum(out)
    assert len(traj) == 12 and np.all(np.diff(traj.timestamps) > 0)
    assert t0 - 1 < traj.timestamps[0] and traj.timestamps[-1] < time.time()  # seconds since the epoch
    header = out.read_text()
    assert f"# input: {url} (live, 320x240 frames" in header and "wall clock when each frame was read" in header
    assert "frames:        12 tracked" in result.stdout


def test_a_live_stream_with_the_back_end_keeps_every_pose(tmp_path, mvo_run):
    frames = [f.image for f in FrameSource(CLIP)]
    with mjpeg_stream(frames, fps=15, count=400) as url:
        ok(mvo_run(url, "--intrinsics", K, "--max-frames", "20", "-o", tmp_path / "t.txt"))
    assert len(read_tum(tmp_path / "t.txt")) == 20  # the window is flushed at the end


@pytest.mark.parametrize("extra", [["--gt", GT], ["--fps", "10"], ["--stride", "2"]])
def test_a_live_source_refuses_what_needs_a_recording(tmp_path, mvo_run, extra):
    result = mvo_run("http://127.0.0.1:9/none.mjpg", "--intrinsics", K, *extra, "-o", tmp_path / "t.txt")
    assert result.exit_code == 2 and "a live source" in result.stderr and "has no recording" in result.stderr
    assert not (tmp_path / "t.txt").exists()


def test_a_live_source_that_does_not_answer_is_one_line(tmp_path, mvo_run):
    result = mvo_run("http://127.0.0.1:9/none.mjpg", "--intrinsics", K, "-o", tmp_path / "t.txt")
    assert result.exit_code == 2 and result.stderr.startswith("error: cannot open the live source")


@pytest.mark.parametrize("suffix, magic", [(".png", b"\x89PNG"), (".pdf", b"%PDF"), (".svg", b"<?xml")])
def test_figures_by_suffix_with_and_without_ground_truth(tmp_path, mvo_run, suffix, magic):
    pytest.importorskip("matplotlib")
    with_gt, without = tmp_path / f"gt{suffix}", tmp_path / f"no{suffix}"
    ok(mvo_run(CLIP, "--intrinsics", K, "--gt", GT, "--plot", with_gt, "--max-frames", "30", "-o", tmp_path / "a"))
    ok(mvo_run(CLIP, "--intrinsics", K, "--plot", without, "--max-frames", "30", "-o", tmp_path / "b"))
    for path in (with_gt, without):
        assert path.read_bytes().startswith(magic) and path.stat().st_size > 20_000
    if suffix == ".svg":
        assert "ATE (m)" in with_gt.read_text() and "arbitrary units" in without.read_text()


def test_json_record_and_quiet(tmp_path, mvo_run):
    record = tmp_path / "run.json"
    result = ok(mvo_run(CLIP, "--intrinsics", K, "--gt", GT, "--json", record, "--quiet", "-o", tmp_path / "t.txt"))
    assert result.stdout == "" and result.stderr == ""
    r = json.loads(record.read_text())
    assert r["frames"] == 80 and r["kind"] == "video" and r["options"]["backend"] == "ba"
    assert r["model"]["flow_source"] == "dis" and r["model"]["input_size"] == [240, 320]
    assert set(r["stages_ms_per_call"]) >= {"preprocess", "dis_flow", "decoder", "backend"}
    assert r["evaluation"]["ate"]["rmse"] < 0.5 and r["fps"] > 0 and r["frames_dropped"] == 0


def test_video_out_has_a_frame_per_pose(tmp_path, mvo_run):
    video = tmp_path / "run.mp4"
    ok(mvo_run(CLIP, "--intrinsics", K, "--video-out", video, "--max-frames", "16", "-o", tmp_path / "t.txt"))
    cap = cv2.VideoCapture(str(video))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 16 and cap.read()[1].shape == (240, 640, 3)


def test_rrd_recording_of_a_run(tmp_path, mvo_run):
    pytest.importorskip("rerun")
    rrd = tmp_path / "run.rrd"
    ok(mvo_run(CLIP, "--intrinsics", K, "--gt", GT, "--rrd", rrd, "--max-frames", "20", "-o", tmp_path / "t.txt"))
    cli = Path(sys.executable).parent / "rerun"
    listing = subprocess.run([str(cli), "rrd", "print", str(rrd)], capture_output=True, text=True,
                             env={**os.environ, "CI": "1"}, timeout=120).stdout
    chunks = [line for line in listing.splitlines() if line.startswith("Chunk(")]
    def rows(entity: str) -> int:
        return sum(int(c.split(" with ")[1].split()[0]) for c in chunks if f" - {entity} - " in c and "Transform3D" in c)

    assert rows("/world/camera") == 20 and any(" - /world/ground_truth - " in c for c in chunks)
    assert rows("/world/live") == 20  # each tracked frame's provisional pose, at once


def test_viewer_and_recording_need_the_viz_extra(tmp_path):
    code = "import sys; sys.modules['rerun'] = None\nfrom mvoformer.cli.run import main; main()"
    done = subprocess.run([sys.executable, "-c", code, CLIP, "--intrinsics", K, "--rrd", str(tmp_path / "r.rrd"),
                           "-o", str(tmp_path / "t.txt")], capture_output=True, text=True)
    assert done.returncode == 2 and done.stderr.strip() == (
        "error: --viz / --rrd need the Rerun SDK: pip install 'mvoformer[viz]' (rerun-sdk)")
    assert not (tmp_path / "t.txt").exists()


@pytest.mark.parametrize("option", ["--json", "--rrd", "--video-out"])
def test_new_outputs_follow_the_outputs_rule(tmp_path, mvo_run, option):
    copy = tmp_path / "gt.txt"
    copy.write_text(Path(GT).read_text())
    result = mvo_run(CLIP, "--intrinsics", K, "--gt", copy, option, copy, "-o", tmp_path / "t.txt")
    assert result.exit_code == 2 and "is the --gt file" in result.stderr and copy.read_text() == Path(GT).read_text()
