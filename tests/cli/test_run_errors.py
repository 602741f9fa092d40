"""mvo-run on bad input: one ``error: ...`` line on stderr, exit code 2, no traceback, nothing computed lost."""

from __future__ import annotations

import hashlib
import json
import shutil

import cv2
import numpy as np
import pytest

from mvoformer.runtime.trajectory import read_tum

from tests.support.bad_inputs import assert_error, image_folder, mjpg_video, textured

K = "100,100,80,60"  # for 160x120 frames


# ------------------------------------------------------------------------ input, found before any model work


def test_missing_and_unreadable_input(tmp_path, fake_model, mvo_run):
    assert_error(mvo_run(tmp_path / "none.mp4", "--intrinsics", K, "--model", fake_model), "input not found")
    (tmp_path / "junk.mp4").write_bytes(b"garbage" * 100)
    assert_error(mvo_run(tmp_path / "junk.mp4", "--intrinsics", K, "--model", fake_model), "cannot open video")
    (tmp_path / "empty").mkdir()
    assert_error(mvo_run(tmp_path / "empty", "--intrinsics", K, "--model", fake_model), "no images")
    assert_error(mvo_run(str(tmp_path / "*.png"), "--intrinsics", K, "--model", fake_model), "no image files match")
    cv2.imwrite(str(tmp_path / "one.png"), textured(0))
    assert_error(mvo_run(tmp_path / "one.png", "--intrinsics", K, "--model", fake_model), "is a single image")


def test_video_without_decodable_frames(tmp_path, model, mvo_run):
    path = mjpg_video(tmp_path / "v.avi", 4)
    data = bytearray(path.read_bytes())
    soi = [i for i in range(len(data) - 1) if data[i] == 0xFF and data[i + 1] == 0xD8]
    for a, b in zip(soi, soi[1:] + [soi[-1] + (soi[-1] - soi[-2])]):
        data[a:b - 8] = bytes(b - 8 - a)  # every frame's JPEG data zeroed
    path.write_bytes(bytes(data))
    result = assert_error(mvo_run(path, "--intrinsics", K, "--model", model, "-o", tmp_path / "t.txt"),
                          f"video {path} has no decodable frames")
    assert result.stderr.count("warning: skipping frame") == 4
    assert not (tmp_path / "t.txt").exists()


def test_fewer_than_two_frames(tmp_path, model, fake_model, mvo_run):
    one = image_folder(tmp_path / "one", n=1)
    assert_error(mvo_run(one, "--intrinsics", K, "--model", fake_model), "fewer than two frames", "gives 1 of 1")
    two = image_folder(tmp_path / "two", n=3)
    assert_error(mvo_run(two, "--intrinsics", K, "--model", fake_model, "--max-frames", 1),
                 "fewer than two frames", "--max-frames 1")
    assert_error(mvo_run(two, "--intrinsics", K, "--model", fake_model, "--start", 2), "fewer than two frames")
    # known only once decoded, still before any output: of two files one is corrupt; an earlier result stays
    (two / "000002.png").unlink()
    (two / "000001.png").write_bytes(b"broken")
    previous = tmp_path / "t.txt"
    previous.write_text("an earlier result\n")
    assert_error(mvo_run(two, "--intrinsics", K, "--model", model, "-o", previous),
                 "fewer than two frames of", "decode (1 of 2, 1 skipped as corrupt)")
    assert previous.read_text() == "an earlier result\n"


@pytest.mark.parametrize("text,fragment", [
    ("100,100,80", "--intrinsics needs 4 comma-separated numbers, got 3"),
    ("100,100,80,60,1", "got 5"),
    ("a,b,c,d", "--intrinsics must be numbers"),
    ("100,nan,80,60", "finite"),
    ("0,100,80,60", "focal lengths must be positive, got fx=0"),
    ("100,-5,80,60", "fy=-5"),
])
def test_malformed_intrinsics(frames, fake_model, text, fragment, mvo_run):
    assert_error(mvo_run(frames, "--intrinsics", text, "--model", fake_model), fragment)


@pytest.mark.parametrize("text", ["100,100,500,60", "100,100,80,-1", "100,100,-0.5,60", "100,100,80,120.5"])
def test_principal_point_checked_against_the_first_frame(frames, model, text, tmp_path, monkeypatch, mvo_run):
    from mvoformer.runtime.run import plan

    def no_model(*args, **kwargs):
        raise AssertionError("the model must not load before the intrinsics are checked")

    monkeypatch.setattr(plan, "load_model_dir", no_model)
    monkeypatch.setattr(plan, "Odometry", no_model)
    cx, cy = text.split(",")[2:]
    assert_error(mvo_run(frames, "--intrinsics", text, "--model", model, "-o", tmp_path / "t.txt"),
                 f"principal point ({float(cx):g}, {float(cy):g}) lies outside the 160x120 image")
    assert not (tmp_path / "t.txt").exists()


def test_missing_intrinsics_and_bad_distortion(frames, fake_model, mvo_run):
    assert_error(mvo_run(frames, "--model", fake_model), "--intrinsics fx,fy,cx,cy is required")
    assert_error(mvo_run(frames, "--intrinsics", K, "--distortion", "0.1,0.2,0", "--model", fake_model),
                 "--distortion needs 4 or 5 or 8 comma-separated numbers, got 3")


@pytest.mark.parametrize("args,fragment", [
    (["--stride", "0"], "--stride must be at least 1, got 0"),
    (["--start", "-1"], "--start must be 0 or more"),
    (["--max-frames", "0"], "--max-frames must be at least 1"),
    (["--fps", "0"], "--fps must be positive"),
    (["--threads", "0"], "--threads must be at least 1"),
])
def test_bad_numbers(frames, fake_model, args, fragment, mvo_run):
    assert_error(mvo_run(frames, "--intrinsics", K, "--model", fake_model, *args), fragment)


def test_dataset_errors(tmp_path, frames, fake_model, mvo_run):
    assert_error(mvo_run(frames, "--dataset", "kitti", "--model", fake_model), "image_2", "missing")
    assert_error(mvo_run(tmp_path / "nothing", "--dataset", "tum", "--model", fake_model), "missing (dataset folder)")


# ------------------------------------------------------------------------ ground truth


def write_gt(path, stamps):
    path.write_text("".join(f"{t:.6f} {0.1 * i} 0 0 0 0 0 1\n" for i, t in enumerate(stamps)))
    return path


def test_scale_gt_without_ground_truth(frames, fake_model, mvo_run):
    assert_error(mvo_run(frames, "--intrinsics", K, "--model", fake_model, "--scale", "gt"),
                 "--scale gt needs ground truth")


def test_ground_truth_without_common_timestamps(frames, fake_model, tmp_path, mvo_run):
    gt = write_gt(tmp_path / "gt.txt", 1000.0 + np.arange(6) / 30.0)
    assert_error(mvo_run(frames, "--intrinsics", K, "--model", fake_model, "--gt", gt),
                 "no common timestamps within 0.01 s", "the frames span [0.000000, 0.166667] s",
                 "the ground truth [1000.000000, 1000.166667] s")
    gt = write_gt(tmp_path / "gt1.txt", [0.0, 5.0, 6.0])
    assert_error(mvo_run(frames, "--intrinsics", K, "--model", fake_model, "--gt", gt, "--scale", "gt"),
                 "only one common timestamp")
    (tmp_path / "bad.txt").write_text("1 2 3\n")
    assert_error(mvo_run(frames, "--intrinsics", K, "--model", fake_model, "--gt", tmp_path / "bad.txt"),
                 "cannot tell the format")
    kitti = tmp_path / "k.txt"
    kitti.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" * 4)  # by index: 4 poses for 6 frames
    assert_error(mvo_run(frames, "--intrinsics", K, "--model", fake_model, "--gt", kitti),
                 "4 poses without timestamps for 6 frames")


# ------------------------------------------------------------------------ outputs, checked before any work


def test_unwritable_outputs_fail_before_any_work(frames, model, tmp_path, mvo_run):
    previous = tmp_path / "old.txt"
    previous.write_text("an earlier result\n")
    base = [frames, "--intrinsics", K, "--model", model]
    cases = [
        (["-o", tmp_path / "no" / "t.txt"], "--output", "the folder", "does not exist"),
        (["-o", tmp_path], "is a folder, not a file name"),
        (["-o", "/proc/version"], "--output /proc/version is not writable"),
        (["-o", previous, "--motions", tmp_path / "no" / "m.txt"], "--motions", "does not exist"),
        (["-o", previous, "--plot", tmp_path / "no" / "p.png"], "--plot", "does not exist"),
        (["-o", previous, "--plot", tmp_path / "p.xyz"], "OpenCV cannot write this image type"),
        (["-o", previous, "--motions", previous], "--output and --motions are the same file"),
    ]
    for extra, *fragments in cases:
        assert_error(mvo_run(*base, *extra), *fragments)
        assert previous.read_text() == "an earlier result\n"  # nothing opened: the old file is intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frames", "old.txt"]


def test_output_on_the_input_video(tmp_path, fake_model, mvo_run):
    video = mjpg_video(tmp_path / "v.avi", 3)
    size = video.stat().st_size
    assert_error(mvo_run(video, "--intrinsics", K, "--model", fake_model, "-o", video), "--output", "is the input file")
    assert video.stat().st_size == size


# ------------------------------------------------------------------------ model directories


def test_model_directory_errors(frames, model, tmp_path, monkeypatch, mvo_run):
    base = [frames, "--intrinsics", K, "-o", tmp_path / "t.txt"]
    assert_error(mvo_run(*base, "--model", tmp_path / "nowhere"), "model directory not found")
    from mvoformer.runtime import model_dir

    monkeypatch.setattr(model_dir, "DEFAULT_MODEL_DIR", tmp_path / "assets" / "default")
    assert_error(mvo_run(*base), "no --model given and the bundled default model is not installed")

    missing = shutil.copytree(model, tmp_path / "missing")
    (missing / "decoder.onnx").unlink()
    assert_error(mvo_run(*base, "--model", missing), "graph file decoder.onnx is missing")

    changed = shutil.copytree(model, tmp_path / "changed")
    with open(changed / "decoder.onnx", "ab") as f:
        f.write(b"\0")
    assert_error(mvo_run(*base, "--model", changed), "sha256 differs from the manifest's")

    shapes = shutil.copytree(model, tmp_path / "shapes")
    manifest = json.loads((shapes / "manifest.json").read_text())
    manifest["graphs"]["decoder"]["inputs"]["flow"] = [1, 2, 64, 80]
    (shapes / "manifest.json").write_text(json.dumps(manifest))
    assert_error(mvo_run(*base, "--model", shapes), "graph 'decoder' input 'flow' [1, 2, 64, 80] does not match "
                 "the manifest's input size 128x160")

    broken = shutil.copytree(model, tmp_path / "broken")
    (broken / "decoder.onnx").write_bytes(b"not a protobuf" * 10)
    manifest = json.loads((broken / "manifest.json").read_text())
    manifest["graphs"]["decoder"]["sha256"] = hashlib.sha256((broken / "decoder.onnx").read_bytes()).hexdigest()
    (broken / "manifest.json").write_text(json.dumps(manifest))
    assert_error(mvo_run(*base, "--model", broken), "decoder.onnx: not an ONNX file")
    assert not (tmp_path / "t.txt").exists()


# ------------------------------------------------------------------------ mid-stream


def test_frame_size_change_mid_stream_keeps_the_poses(tmp_path, model, mvo_run):
    folder = image_folder(tmp_path / "frames", n=5)
    for i in range(5, 8):
        cv2.imwrite(str(folder / f"{i:06d}.png"), textured(i, size=(100, 150)))
    out, motions = tmp_path / "t.txt", tmp_path / "m.txt"
    result = assert_error(mvo_run(folder, "--intrinsics", K, "--model", model, "-o", out, "--motions", motions),
                          "frame size changed mid-stream: 150x100, the stream started at 160x120")
    assert "5 tracked, 4 motions, 0 corrupt frames skipped (stopped by an error)" in result.stdout
    assert len(read_tum(out)) == 5
    assert len([line for line in motions.read_text().splitlines() if not line.startswith("#")]) == 4
