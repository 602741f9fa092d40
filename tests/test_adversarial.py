"""An adversarial pass over the four commands: bad input of every kind a user (or someone careless, or hostile)
may give. Each case must end in one ``error: ...`` line and exit 2 (or succeed where the input is odd but
valid), never a traceback or a hang, and must leave every file it was given byte for byte as it was.

The world is one folder of user files: frames, a video, ground truth in each format, calibration files, a
model directory, a dataset sequence and checkpoints. Cases name them as ``{w}/...``; a case may write only
below ``{w}/out``, which starts empty. Cases that could hang (FIFOs, devices, absurd counts) run in a
subprocess with a timeout.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from mvoformer.runtime.model_dir import DEFAULT_MODEL_DIR

from tests.support.bad_inputs import image_folder, mjpg_video, snapshot

K = "100,100,80,60"  # for the 160x120 frames
HANG_LIMIT_S = 60  # a case that runs longer hangs (a refused one takes a second)


def tum(stamps, scale=1.0):
    return "".join(f"{t:.6f} {scale * 0.1 * i} {scale * 0.01 * i * i} {scale * 0.05 * np.sin(i)} 0 0 0 1\n"
                   for i, t in enumerate(stamps))


def safetensors_bytes(header: bytes, data: bytes = b"") -> bytes:
    return struct.pack("<Q", len(header)) + header + data


def make_world(w: Path) -> None:
    image_folder(w / "frames")
    mjpg_video(w / "video.avi", 6)
    (w / "gt.txt").write_text(tum(np.arange(6) / 30))
    (w / "gt_huge.txt").write_text(tum(np.arange(6) / 30, scale=1e300))
    (w / "gt_nan.txt").write_text(tum(np.arange(6) / 30).replace("0.100000", "nan", 1) + "0.5 nan 0 0 0 0 0 1\n")
    (w / "gt_zero_quat.txt").write_text("0 0 0 0 0 0 0 0\n0.1 1 0 0 0 0 0 1\n")
    (w / "gt_kitti4.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" * 4)
    (w / "gt_scaled_kitti.txt").write_text("2 0 0 0 0 2 0 0 0 0 2 0\n" * 6)
    (w / "binary.txt").write_bytes(bytes(range(256)) * 4)
    (w / "empty.txt").write_text("")
    (w / "comments.txt").write_text("# nothing but comments\n#\n")
    (w / "calib.txt").write_text("100 100 80 60\n")
    (w / "calib_bad.txt").write_text("100 100 80\n")
    (w / "calib_kitti.txt").write_text("P0: " + " ".join(["1"] * 11) + "\n")
    os.mkfifo(w / "fifo")
    (w / "loop_a").symlink_to(w / "loop_b")
    (w / "loop_b").symlink_to(w / "loop_a")
    (w / "out").mkdir()
    (w / "out" / "old.txt").write_text("an earlier result\n")
    mixed = image_folder(w / "mixed", n=4)
    (mixed / "000004.png").mkdir()  # a folder named like a frame
    (mixed / "000005.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 20)  # a PNG signature and nothing else
    cv2.imwrite(str(mixed / "000006.png"), np.zeros((120, 160, 3), np.uint8))
    one = image_folder(w / "one", n=1)
    (one / "000001.jpg").write_bytes(b"\xff\xd8\xff" + os.urandom(300))
    model = shutil.copytree(DEFAULT_MODEL_DIR, w / "model")
    manifest = json.loads((model / "manifest.json").read_text())
    for name, change in {"m_outside": ("file", "../model/decoder.onnx"), "m_abs": ("file", str(model / "decoder.onnx")),
                         "m_int": ("file", 123), "m_sha": ("sha256", None)}.items():
        bad = shutil.copytree(model, w / name)
        entry = dict(manifest["graphs"]["decoder"], **{change[0]: change[1]})
        (bad / "manifest.json").write_text(json.dumps(dict(manifest, graphs={"decoder": entry})))
    for name, text in {"m_list": "[]", "m_deep": "[" * 200000 + "]" * 200000, "m_null_input": json.dumps(
            dict(manifest, input=None)), "m_graphs_list": json.dumps(dict(manifest, graphs=[]))}.items():
        bad = shutil.copytree(model, w / name)
        (bad / "manifest.json").write_text(text)
    fifo_graph = shutil.copytree(model, w / "m_fifo")
    (fifo_graph / "decoder.onnx").unlink()
    os.mkfifo(fifo_graph / "decoder.onnx")
    seq = w / "kitti" / "00"
    image_folder(seq / "image_2")
    (seq / "calib.txt").write_text("P0: 1 2 3\n")
    (seq / "times.txt").write_text("".join(f"{0.1 * i}\n" for i in range(6)))
    (w / "bad.safetensors").write_bytes(safetensors_bytes(b"{not json"))
    (w / "huge_header.safetensors").write_bytes(safetensors_bytes(b"{}")[:8].replace(b"\x02", b"\xff") + b"{}")
    (w / "odd_dtype.safetensors").write_bytes(safetensors_bytes(
        json.dumps({"query_embed.weight": {"dtype": "U32", "shape": [2], "data_offsets": [0, 8]}}).encode(), b"\0" * 8))
    (w / "pickle.pth").write_bytes(b"\x80\x04cos\nsystem\n(S'touch /tmp/pwned'\ntR.")
    (w / "recipe.toml").write_text("name = 'x'\nepochs = 'many'\n")


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    w = tmp_path_factory.mktemp("world")
    make_world(w)
    return w


# (command, arguments, what the one error line says; None: the command must succeed)
CASES = [
    # mvo-run: the input
    ("mvo-run", ["{w}/nothing.mp4", "--intrinsics", K], "input not found"),
    ("mvo-run", ["{w}/loop_a", "--intrinsics", K], "input not found"),
    ("mvo-run", ["{w}/binary.txt", "--intrinsics", K], "cannot open video"),
    ("mvo-run", ["{w}/empty.txt", "--intrinsics", K], "cannot open video"),
    ("mvo-run", ["{w}/frames/000000.png", "--intrinsics", K], "is a single image"),
    ("mvo-run", ["{w}/one", "--intrinsics", K], "fewer than two frames of"),
    ("mvo-run", ["{w}/out", "--intrinsics", K], "no images"),
    ("mvo-run", ["{w}/frames/*.jpg", "--intrinsics", K], "no image files match"),
    ("mvo-run", ["{w}/mixed", "--intrinsics", K, "-o", "{w}/out/m.txt"], None),  # a folder and a dud skipped
    # mvo-run: numbers
    ("mvo-run", ["{w}/frames", "--intrinsics", "364,,368,165"], "has an empty item"),
    ("mvo-run", ["{w}/frames", "--intrinsics", "1e-300,1e-300,80,60"], "no pinhole camera has it"),
    ("mvo-run", ["{w}/frames", "--intrinsics", "100,100,80,60,1"], "needs 4"),
    ("mvo-run", ["{w}/frames", "--intrinsics", "100,100,-80,60"], "lies outside the 160x120 image"),
    ("mvo-run", ["{w}/frames", "--intrinsics", "inf,100,80,60"], "finite"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--distortion", "nan,0,0,0"], "finite"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--distortion", "0,0,0,0,0,0,0,1e9"], "beyond any lens"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--fps", "1e-320"], "no camera's frame rate"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--fps", "-inf"], "--fps must be positive"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--stride", "0"], "--stride must be at least 1"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--start", str(10 ** 30)], "fewer than two frames to track"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--max-frames", "-3"], "--max-frames must be at least 1"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--t-max-diff", "nan"], "--t-max-diff must be a finite"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--stride", "1.5"], "Invalid value for '--stride'"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--device", "gpu"], "Invalid value for '--device'"),
    # mvo-run: calibration files
    ("mvo-run", ["{w}/frames", "--calib", "{w}/calib_bad.txt"], "needs 4 or 8 or 9 or 12 numbers"),
    ("mvo-run", ["{w}/frames", "--calib", "{w}/calib_kitti.txt"], "a projection row needs 12 numbers, got 11"),
    ("mvo-run", ["{w}/frames", "--calib", "{w}/binary.txt"], "calibration file"),
    ("mvo-run", ["{w}/frames", "--calib", "{w}/out"], "is not a regular file"),
    ("mvo-run", ["{w}/frames", "--calib", "{w}/calib.txt", "--distortion", "0,0,0,0", "--calib-row", "2"],
     "--calib-row 2 names a KITTI projection row"),
    # mvo-run: ground truth
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--gt", "{w}/gt_huge.txt"], "beyond any camera's"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--gt", "{w}/gt_nan.txt"], "non-finite value"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--gt", "{w}/gt_zero_quat.txt"], "cannot be normalised"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--gt", "{w}/gt_kitti4.txt"], "4 poses without timestamps for 6"),
    ("mvo-run", ["{w}/video.avi", "--intrinsics", K, "--gt", "{w}/gt_kitti4.txt"], "4 poses without timestamps"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--gt", "{w}/gt_scaled_kitti.txt"], "is not a rotation"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--gt", "{w}/binary.txt"], "not a text file"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--gt", "{w}/empty.txt"], "empty file"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--gt", "{w}/comments.txt"], "empty file"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--gt", "{w}/out"], "not a file"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--scale", "gt"], "--scale gt needs ground truth"),
    # mvo-run: outputs onto what it reads, or onto each other
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "-o", "{w}/frames/000002.png"], "is a frame of the input"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--plot", "{w}/frames/000002.png"], "is a frame of the input"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--gt", "{w}/gt.txt", "--motions", "{w}/gt.txt"], "the --gt file"),
    ("mvo-run", ["{w}/frames", "--calib", "{w}/calib.txt", "-o", "{w}/calib.txt"], "is the calibration file"),
    ("mvo-run", ["{w}/video.avi", "--intrinsics", K, "-o", "{w}/video.avi"], "is the input file"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--model", "{w}/model", "-o", "{w}/model/manifest.json"],
     "is a file of the model directory"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "-o", "{w}/out/a.txt", "--motions", "{w}/out/../out/a.txt"],
     "are the same file"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "-o", "-", "--motions", "-"], "both go to standard output"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "-o", "{w}/out"], "is a folder"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "-o", "{w}/nowhere/t.txt"], "does not exist"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "-o", "{w}/fifo"], "is not a regular file"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--plot", "{w}/out/p.xyz"], "OpenCV cannot write"),
    # mvo-run: model directories
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--model", "{w}/m_outside"], "file must be a file name inside"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--model", "{w}/m_abs"], "file must be a file name inside"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--model", "{w}/m_int"], "file must be a file name inside"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--model", "{w}/m_sha"], "sha256 must be 64 hex digits"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--model", "{w}/m_list"], "not an mvoformer manifest"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--model", "{w}/m_deep"], "not valid JSON"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--model", "{w}/m_null_input"], "'input' must be an object"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--model", "{w}/m_graphs_list"], "'graphs' must be an object"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--model", "{w}/m_fifo"], "must be a plain file"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--model", "{w}/frames"], "is not a model directory"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--model", "{w}/gt.txt"], "model directory not found"),
    # mvo-run: datasets
    ("mvo-run", ["{w}/kitti/00", "--dataset", "kitti"], "a projection row needs 12 numbers, got 3"),
    ("mvo-run", ["{w}/frames", "--dataset", "euroc"], "mav0"),
    ("mvo-run", ["{w}/gt.txt", "--dataset", "tum"], "rgb.txt: missing"),
    # mvo-eval
    ("mvo-eval", ["{w}/gt.txt", "{w}/gt_huge.txt"], "beyond any camera's"),
    ("mvo-eval", ["{w}/gt.txt", "{w}/fifo"], "not a file"),
    ("mvo-eval", ["{w}/gt.txt", "{w}/binary.txt"], "not a text file"),
    ("mvo-eval", ["{w}/gt.txt", "{w}/gt.txt", "--json", "{w}/gt.txt"], "is the REF file"),
    ("mvo-eval", ["{w}/gt.txt", "{w}/gt.txt", "--plot", "{w}/out/p.png", "--json", "{w}/out/r.json"], None),
    ("mvo-eval", ["{w}/gt.txt", "{w}/gt.txt", "--delta", "inf", "--delta-unit", "m"], "positive and finite"),
    ("mvo-eval", ["{w}/gt.txt", "{w}/gt.txt", "--delta", "-1"], "positive integer"),
    ("mvo-eval", ["{w}/gt.txt", "{w}/gt.txt", "--t-max-diff", "-0.5"], "--t-max-diff must be a finite"),
    ("mvo-eval", ["{w}/gt.txt", "{w}/gt_kitti4.txt"], "poses pair by index, but the estimate has 4 poses"),
    ("mvo-eval", ["{w}/kitti/00", "{w}/gt.txt"], "a projection row needs 12 numbers"),
    ("mvo-eval", ["{w}/gt.txt"], "Missing argument 'est'"),
    # mvo-export
    ("mvo-export", ["--mvoformer", "{w}/bad.safetensors", "--out", "{w}/out/m"], "not valid safetensors"),
    ("mvo-export", ["--mvoformer", "{w}/huge_header.safetensors", "--out", "{w}/out/m"], "not valid safetensors"),
    ("mvo-export", ["--mvoformer", "{w}/odd_dtype.safetensors", "--out", "{w}/out/m"], "--mvoformer"),
    ("mvo-export", ["--mvoformer", "{w}/pickle.pth", "--out", "{w}/out/m"], "not a readable checkpoint"),
    ("mvo-export", ["--mvoformer", "{w}/frames", "--out", "{w}/out/m"], "not a file"),
    ("mvo-export", ["--mvoformer", "{w}/gt.txt", "--out", "{w}/gt.txt"], "exists and is not a directory"),
    ("mvo-export", ["--mvoformer", "{w}/gt.txt", "--out", "{w}/out/m", "--height", "100000"], "from 128 to 4096"),
    ("mvo-export", ["--mvoformer", "{w}/gt.txt", "--out", "{w}/out/m", "--width", "-640"], "from 128 to 4096"),
    ("mvo-export", ["--mvoformer", "{w}/model/decoder.onnx", "--out", "{w}/model", "--force"],
     "exporting replaces its decoder.onnx, which is the --mvoformer file"),
    ("mvo-export", ["--mvoformer", "{w}/gt.txt", "--out", "{w}/out/m", "--sea-raft-variant", "XL"], "Invalid value"),
    # mvo-train
    ("mvo-train", ["--config", "{w}/recipe.toml", "--dry-run"], "epochs"),
    ("mvo-train", ["--config", "{w}/binary.txt", "--dry-run"], "binary.txt"),
    ("mvo-train", ["--config", "default_model", "--seed", str(2 ** 70), "--dry-run"], "seed must be from 0"),
    ("mvo-train", ["--config", "default_model", "--workers", "100000", "--dry-run"], "far beyond this machine"),
    ("mvo-train", ["--config", "default_model", "--threads", "100000", "--dry-run"], "far beyond this machine"),
    ("mvo-train", ["--config", "default_model", "--max-minutes", "nan", "--dry-run"], "finite"),
    ("mvo-train", ["--config", "default_model", "--set", "=3", "--dry-run"], "--set takes KEY=VALUE"),
    ("mvo-train", ["--resume", "{w}/gt.txt"], "not a readable checkpoint"),
    ("mvo-train", ["--config", "default_model", "--precision", "fp4"], "Invalid value for '--precision'"),
]


def command(name: str):
    import importlib

    return importlib.import_module(f"mvoformer.cli.{name.removeprefix('mvo-')}").app


@pytest.mark.parametrize("name, args, fragment", CASES, ids=[f"{c[0]} {' '.join(c[1])}"[:90] for c in CASES])
def test_bad_input_is_one_line_and_changes_nothing(world, runner, name, args, fragment, monkeypatch):
    monkeypatch.chdir(world / "out")  # a default output name lands here, never beside the user's files
    argv = [a.replace("{w}", str(world)) for a in args]
    before = {k: v for k, v in snapshot(world).items() if not k.startswith("out")}
    result = runner.invoke(command(name), argv)
    assert "Traceback" not in result.output and not isinstance(result.exception, (AssertionError, TypeError,
                                                                                    KeyError, AttributeError))
    if fragment is None:
        assert result.exit_code == 0, result.output
    else:
        lines = result.stderr.strip().splitlines()
        assert result.exit_code == 2 and lines and lines[-1].startswith("error: "), (result.stdout, result.stderr)
        assert [line for line in lines if line.startswith("error: ")] == [lines[-1]]
        assert fragment in lines[-1], lines[-1]
    assert {k: v for k, v in snapshot(world).items() if not k.startswith("out")} == before
    assert (world / "out" / "old.txt").read_text() == "an earlier result\n"


# Cases where a careless implementation would block forever: run as processes with a time limit.
HANG_CASES = [
    ("mvo-run", ["{w}/fifo", "--intrinsics", K], "neither a file nor a folder"),
    ("mvo-run", ["/dev/zero", "--intrinsics", K], "neither a file nor a folder"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--threads", "100000"], "far beyond this machine"),
    ("mvo-run", ["{w}/frames", "--calib", "{w}/fifo"], "is not a regular file"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--gt", "{w}/fifo"], "not a file"),
    ("mvo-run", ["{w}/frames", "--intrinsics", K, "--model", "{w}/m_fifo"], "must be a plain file"),
    ("mvo-eval", ["{w}/gt_huge.txt", "{w}/gt_huge.txt"], "beyond any camera's"),
    ("mvo-eval", ["/dev/zero", "{w}/gt.txt"], "not a file"),
    ("mvo-export", ["--mvoformer", "{w}/fifo", "--out", "{w}/out/m"], "not a file"),
]


@pytest.mark.parametrize("name, args, fragment", HANG_CASES, ids=[" ".join(c[1])[:80] for c in HANG_CASES])
def test_no_hang(world, name, args, fragment):
    argv = [a.replace("{w}", str(world)) for a in args]
    code = f"import sys; from mvoformer.cli.{name.removeprefix('mvo-')} import main; sys.argv = {[name, *argv]!r}; main()"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=HANG_LIMIT_S,
                          cwd=world / "out")
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert done.stderr.strip().splitlines()[-1].startswith("error: ") and fragment in done.stderr, done.stderr
