"""mvo-run's options as the field's tools take them: absurd values refused up front, calibration files as DPVO,
DROID-SLAM and KITTI write them, and timestamps that say where they come from."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tests.support.bad_inputs import assert_error, image_folder, mjpg_video

K = "100,100,80,60"  # for 160x120 frames


def tum_lines(stamps):
    """TUM lines on a curve (a straight line would leave the Sim(3) alignment degenerate)."""
    return "".join(f"{t:.6f} {0.1 * i} {0.01 * i * i} {0.05 * np.sin(i)} 0 0 0 1\n" for i, t in enumerate(stamps))


def kitti_lines(n):
    return "".join(f"1 0 0 {0.1 * i} 0 1 0 {0.01 * i * i} 0 0 1 {0.05 * np.sin(i)}\n" for i in range(n))


def ok(result):
    assert result.exit_code == 0 and "Traceback" not in result.output, (result.stdout, result.stderr)
    return result


# ------------------------------------------------------------------------ bounds, checked before any model work


@pytest.mark.parametrize("args, fragment", [
    (["--threads", "100000"], "--threads 100000 is far beyond this machine's"),
    (["--fps", "inf"], "--fps inf is no camera's frame rate"),
    (["--fps", "1e-320"], "is no camera's frame rate"),
    (["--fps", "nan"], "--fps must be positive, got nan"),
    (["--t-max-diff", "inf"], "--t-max-diff must be a finite number of seconds"),
    (["--t-max-diff", "-1"], "--t-max-diff must be a finite number of seconds"),
    (["--intrinsics", "364,,368,165,114"], "--intrinsics has an empty item: '364,,368,165,114'"),
    (["--distortion", "0.1,0,,0"], "--distortion has an empty item"),
    (["--distortion", "0,0,0,0,1e30"], "k3 = 1e+30 is beyond any lens"),
    (["--intrinsics", "1e30,1e30,80,60"], "fx=1e+30 pixels gives a 160x120 image"),
    (["--track-view", "0.5"], "--track-view must be a factor from 1 to 4 (1: the network's input), got 0.5"),
    (["--track-view", "nan"], "--track-view must be a factor from 1 to 4"),
    (["--track-view", "2", "--backend", "none"], "--track-view sets where the back end tracks points: it needs "
                                                  "--backend ba"),
])
def test_absurd_values_are_refused_up_front(frames, fake_model, mvo_run, args, fragment):
    options = dict(zip(args[::2], args[1::2]))
    intrinsics = [] if "--intrinsics" in options else ["--intrinsics", K]
    assert_error(mvo_run(frames, *intrinsics, "--model", fake_model, *args), fragment)


def test_a_principal_point_far_from_the_centre_is_a_warning(frames, model, tmp_path, mvo_run):
    result = ok(mvo_run(frames, "--intrinsics", "100,100,150,60", "--model", model, "-o", tmp_path / "t.txt"))
    assert result.stderr.count("warning: intrinsics: the principal point (150, 60) is far from the centre (80, 60) "
                               "of the 160x120 frames") == 1


# ------------------------------------------------------------------------ calibration files


def kitti_calib(path, cx_by_row):
    path.write_text("".join(f"P{i}: " + " ".join(str(v) for v in [100, 0, cx, -40 * i, 0, 100, 60, 0, 0, 0, 1, 0])
                            + "\n" for i, cx in enumerate(cx_by_row)))
    return path


def header_intrinsics(path):
    return next(line for line in path.read_text().splitlines() if line.startswith("# intrinsics:"))


def test_kitti_calib_takes_the_image_folders_row(tmp_path, model, mvo_run):
    seq = tmp_path / "00"
    image_folder(seq / "image_2")
    calib = kitti_calib(seq / "calib.txt", [78, 79, 81, 82])
    ok(mvo_run(seq / "image_2", "--calib", calib, "--model", model, "-o", tmp_path / "a.txt"))
    assert "fx 100 fy 100 cx 81 cy 60" in header_intrinsics(tmp_path / "a.txt")  # image_2 -> P2
    ok(mvo_run(seq / "image_2", "--calib", calib, "--calib-row", 3, "--model", model, "-o", tmp_path / "b.txt"))
    assert "cx 82 cy 60" in header_intrinsics(tmp_path / "b.txt")
    other = image_folder(tmp_path / "frames")
    assert_error(mvo_run(other, "--calib", calib, "--model", model), "name the camera's row with --calib-row")
    assert_error(mvo_run(other, "--intrinsics", K, "--calib-row", 2, "--model", model),
                 "--calib-row needs a calibration file")


def test_droid_twelve_number_line(tmp_path, frames, model, mvo_run):
    calib = tmp_path / "calib.txt"
    calib.write_text("100 100 80 60 0.01 0 0 0 0 0 0 0\n")
    ok(mvo_run(frames, "--calib", calib, "--model", model, "-o", tmp_path / "t.txt"))
    assert "distortion: 0.01,0,0,0,0,0,0,0" in header_intrinsics(tmp_path / "t.txt")


# ------------------------------------------------------------------------ timestamps


def test_assumed_fps_is_stated_in_header_and_summary(frames, model, tmp_path, mvo_run):
    result = ok(mvo_run(frames, "--intrinsics", K, "--model", model, "-o", tmp_path / "t.txt"))
    assumed = "frame index / 30 fps, assumed: the image names are not timestamps (set --fps)"
    assert f"timestamps: {assumed}" in (tmp_path / "t.txt").read_text()
    assert f"timestamps:    {assumed}" in result.stdout
    result = ok(mvo_run(frames, "--intrinsics", K, "--model", model, "-o", tmp_path / "t.txt", "--fps", 10))
    assert "timestamps: frame index / 10 fps (--fps)" in (tmp_path / "t.txt").read_text()
    assert "timestamps:    frame index / 10 fps (--fps)" in result.stdout


def test_few_matched_poses_name_the_likely_cause(tmp_path, model, mvo_run):
    """26 frames named by index, ground truth at 10 Hz: at the assumed 30 fps only 9 frames have a pose."""
    frames = image_folder(tmp_path / "frames", n=26)
    gt = tmp_path / "gt.txt"
    gt.write_text(tum_lines(np.arange(26) / 10))
    result = ok(mvo_run(frames, "--intrinsics", K, "--model", model, "-o", tmp_path / "t.txt", "--gt", gt))
    assert ("warning: only 9 of 26 frames have a ground-truth pose within 0.01 s (timestamps: frame index / 30 fps, "
            "assumed: the image names are not timestamps (set --fps)): the frame rate is assumed (30 fps): give the "
            "recording's --fps") in result.stderr
    result = ok(mvo_run(frames, "--intrinsics", K, "--model", model, "-o", tmp_path / "t.txt", "--gt", gt,
                        "--fps", 10))
    assert "warning: only" not in result.stderr and "matched:       26 pose pairs" in result.stdout


def test_video_ground_truth_without_timestamps_must_count_the_frames(tmp_path, model, mvo_run):
    video = mjpg_video(tmp_path / "v.avi", 6)
    kitti = tmp_path / "poses.txt"
    kitti.write_text(kitti_lines(4))
    assert_error(mvo_run(video, "--intrinsics", K, "--model", model, "--gt", kitti),
                 "poses.txt: 4 poses without timestamps for 6 frames (poses pair with frames by index)")
    kitti.write_text(kitti_lines(6))
    result = ok(mvo_run(video, "--intrinsics", K, "--model", model, "--gt", kitti, "-o", tmp_path / "t.txt"))
    assert "matched:       6 pose pairs" in result.stdout


def test_duplicate_ground_truth_timestamps_are_warned_of(frames, model, tmp_path, mvo_run):
    gt = tmp_path / "gt.txt"
    gt.write_text(tum_lines([0, 1 / 30, 1 / 30, 0.1, 0.1333, 0.1667]))
    result = ok(mvo_run(frames, "--intrinsics", K, "--model", model, "-o", tmp_path / "t.txt", "--gt", gt))
    assert "warning:       the ground truth has 1 duplicate timestamp: poses at one time cannot be told apart" \
        in result.stdout


def test_track_view_tracks_on_the_finer_source_and_says_where(frames, model, tmp_path, mvo_run):
    """--track-view 2: 320x256 frames for the tiny model's 160x128 input give the back end their own pixels,
    and the header says so; frames no finer than the input give nothing finer, and the header says that."""
    rng = np.random.default_rng(0)
    base = cv2.resize(rng.integers(0, 255, (60, 80, 3), dtype=np.uint8), (400, 300), interpolation=cv2.INTER_CUBIC)
    fine = tmp_path / "fine"
    fine.mkdir()
    for i in range(6):
        cv2.imwrite(str(fine / f"{i:06d}.png"), np.ascontiguousarray(base[20 + i:276 + i, 30 + 3 * i:350 + 3 * i]))
    for folder, k, name, note in ((fine, "200,200,160,128", "a.txt", "(320x256 here)"),
                                  (frames, K, "b.txt", "(the frames are no finer than the network's input")):
        ok(mvo_run(folder, "--intrinsics", k, "--model", model, "--track-view", "2", "-o", tmp_path / name))
        backend = next(line for line in (tmp_path / name).read_text().splitlines() if line.startswith("# backend:"))
        assert "tracks on the source's pixels, up to 2x the network's input " + note in backend, backend
