"""Nothing a user owns is lost: no mvo-run output may be a file the run reads (frames, video, ground truth,
calibration, dataset files, model files) or another output, and a refused run leaves an earlier result
byte for byte; '-' writes the trajectory (or the motions) to standard output, the summary to stderr."""

from __future__ import annotations

import os
import shutil

import cv2
import numpy as np
import pytest

from mvoformer.runtime.model_dir import DEFAULT_MODEL_DIR
from mvoformer.runtime.run.outputs import read_motions

from tests.support.bad_inputs import assert_error, image_folder, snapshot, textured

K = "100,100,80,60"  # for 160x120 frames


@pytest.fixture
def work(tmp_path):
    """A folder with frames, a TUM ground truth, a calibration file and an earlier result."""
    image_folder(tmp_path / "frames")
    (tmp_path / "gt.txt").write_text("".join(f"{i / 30:.6f} {0.1 * i} 0 0 0 0 0 1\n" for i in range(6)))
    (tmp_path / "calib.txt").write_text("100 100 80 60\n")
    (tmp_path / "old.txt").write_text("an earlier result\n")
    return tmp_path


def refused_untouched(mvo_run, folder, args, *fragments):
    """mvo-run on ``args`` is one error line naming ``fragments``, and nothing under ``folder`` changed."""
    before = snapshot(folder)
    assert_error(mvo_run(*args), *fragments)
    assert snapshot(folder) == before


# ------------------------------------------------------------------------ outputs never replace what is read


@pytest.mark.parametrize("option, name", [("-o", "--output"), ("--motions", "--motions")])
def test_no_output_is_the_ground_truth_or_the_calibration(work, model, mvo_run, option, name):
    base = [work / "frames", "--calib", work / "calib.txt", "--gt", work / "gt.txt", "--model", model]
    for target, what in ((work / "gt.txt", "the --gt file"), (work / "calib.txt", "the calibration file")):
        extra = [option, target] if option == "-o" else ["-o", work / "old.txt", option, target]
        refused_untouched(mvo_run, work, [*base, *extra], f"{name} {target} is {what}: an output never replaces "
                          "what the command reads")


@pytest.mark.parametrize("option", ["-o", "--plot"])
def test_no_output_is_a_frame_of_the_input(work, model, mvo_run, option):
    frame = work / "frames" / "000003.png"
    os.link(frame, work / "hard.png")
    (work / "soft.png").symlink_to(frame)
    for target in (frame, work / "frames" / ".." / "frames" / "000003.png", work / "hard.png", work / "soft.png"):
        extra = [option, target] if option == "-o" else ["-o", work / "old.txt", option, target]
        refused_untouched(mvo_run, work, [work / "frames", "--intrinsics", K, "--model", model, *extra],
                          "is a frame of the input")
    pattern = str(work / "frames" / "*.png")
    refused_untouched(mvo_run, work, [pattern, "--intrinsics", K, "--model", model, option, frame],
                      "is a frame of the input")


def test_no_output_is_a_file_of_the_dataset_or_the_model(work, mvo_run):
    root = work / "kitti" / "00"
    image_folder(root / "image_2")
    row = " ".join(str(v) for v in [100, 0, 80, 0, 0, 100, 60, 0, 0, 0, 1, 0])
    (root / "calib.txt").write_text("".join(f"P{i}: {row}\n" for i in range(4)))
    (root / "times.txt").write_text("".join(f"{0.1 * i}\n" for i in range(6)))
    (root / "poses.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" * 6)
    for name in ("calib.txt", "times.txt", "poses.txt"):
        refused_untouched(mvo_run, work, [root, "--dataset", "kitti", "-o", root / name], "is a file of the dataset")
    refused_untouched(mvo_run, work, [root, "--dataset", "kitti", "--motions", root / "image_2" / "000001.png"],
                      "is a frame of the input")
    model = shutil.copytree(DEFAULT_MODEL_DIR, work / "model")
    for name in ("manifest.json", "decoder.onnx"):
        refused_untouched(mvo_run, work, [work / "frames", "--intrinsics", K, "--model", model, "-o", model / name],
                          "is a file of the model directory")


def test_two_outputs_are_never_one_file(work, model, mvo_run):
    os.link(work / "old.txt", work / "other.txt")
    refused_untouched(mvo_run, work, [work / "frames", "--intrinsics", K, "--model", model, "-o", work / "old.txt",
                                      "--motions", work / "other.txt"], "--output and --motions are the same file")


# ------------------------------------------------------------------------ a refused run leaves the earlier result


def test_checks_known_before_the_first_pose_come_before_any_output(work, model, mvo_run):
    old = ["-o", work / "old.txt", "--motions", work / "old_m.txt"]
    (work / "old_m.txt").write_text("earlier motions\n")
    base = [work / "frames", "--model", model, *old]
    refused_untouched(mvo_run, work, [*base, "--intrinsics", "1e-300,1e-300,80,60"], "fx=1e-300 pixels")
    refused_untouched(mvo_run, work, [*base, "--intrinsics", K, "--distortion", "1e30,0,0,0"], "beyond any lens")
    # frames that cannot be decoded: all but one of the folder's
    broken = image_folder(work / "broken", n=4)
    for i in range(1, 4):
        (broken / f"{i:06d}.png").write_bytes(b"\x89PNG broken")
    refused_untouched(mvo_run, work, [broken, "--intrinsics", K, "--model", model, *old],
                      "fewer than two frames of", "decode (1 of 4, 3 skipped as corrupt)")
    # the second frame of another size, or of a type the network cannot take
    sizes = image_folder(work / "sizes", n=3)
    cv2.imwrite(str(sizes / "000001.png"), textured(1, size=(100, 150)))
    refused_untouched(mvo_run, work, [sizes, "--intrinsics", K, "--model", model, *old],
                      "frame size changed mid-stream: 150x100, the stream started at 160x120")
    signed = image_folder(work / "signed", n=3)
    for i in range(3):
        (signed / f"{i:06d}.png").unlink()
        cv2.imwrite(str(signed / f"{i:06d}.tif"), textured(i)[:, :, 0].astype(np.int16))
    refused_untouched(mvo_run, work, [signed, "--intrinsics", K, "--model", model, *old],
                      "frames must be 8- or 16-bit images, got dtype int16")


# ------------------------------------------------------------------------ standard output


def test_trajectory_to_standard_output_and_the_summary_to_stderr(work, model, mvo_run):
    result = mvo_run(work / "frames", "--intrinsics", K, "--model", model, "-o", "-", "--motions", work / "m.txt")
    assert result.exit_code == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith("# mvo-run") and lines[8] == "# convention: camera"
    poses = [line.split() for line in lines if not line.startswith("#")]
    assert len(poses) == 6 and all(len(p) == 8 for p in poses)
    assert "frames:        6 tracked" in result.stderr and "trajectory:    standard output (6 poses)" in result.stderr
    assert not (work / "-").exists() and len(read_motions(work / "m.txt")) == 5
    result = mvo_run(work / "frames", "--intrinsics", K, "--model", model, "-o", work / "t.txt", "--motions", "-")
    assert result.exit_code == 0 and len(read_motions_text(result.stdout)) == 5


def read_motions_text(text):
    return [line for line in text.splitlines() if line and not line.startswith("#")]


def test_standard_output_takes_one_output(work, model, mvo_run):
    refused_untouched(mvo_run, work, [work / "frames", "--intrinsics", K, "--model", model, "-o", "-", "--motions",
                                      "-"], "--output and --motions both go to standard output")
    refused_untouched(mvo_run, work, [work / "frames", "--intrinsics", K, "--model", model, "--plot", "-"],
                      "--plot -: this output cannot go to standard output")


def test_a_closed_pipe_ends_the_run_quietly(work, model):
    """``mvo-run ... -o - | head -3``: the reader goes away; no error message, no traceback, exit 141."""
    import subprocess
    import sys

    code = "from mvoformer.cli.run import main; main()"
    command = (f"{sys.executable} -c '{code}' {work / 'frames'} --intrinsics {K} --model {model} -o - | head -3")
    done = subprocess.run(["bash", "-o", "pipefail", "-c", command], capture_output=True, text=True)
    assert done.stdout.splitlines()[0].startswith("# mvo-run") and len(done.stdout.splitlines()) == 3
    assert "Traceback" not in done.stderr and "error" not in done.stderr.lower(), done.stderr
    assert done.returncode in (0, 141)  # 0 when the run had written everything before head closed the pipe


# ------------------------------------------------------------------------ default names


def test_default_names_of_kitti_folders_differ(work, model, mvo_run, monkeypatch):
    for seq in ("00", "01"):
        image_folder(work / "kitti" / seq / "image_2")
    monkeypatch.chdir(work)
    for seq in ("00", "01"):
        assert mvo_run(work / "kitti" / seq / "image_2", "--intrinsics", K, "--model", model).exit_code == 0
    assert (work / "00_image_2_traj.txt").is_file() and (work / "01_image_2_traj.txt").is_file()
