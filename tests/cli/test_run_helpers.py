"""The small runtime pieces under mvo-run: progress line, warnings, GT step lengths, inputs and outputs."""

from __future__ import annotations

import io
import logging

import cv2
import numpy as np
import pytest

from mvoformer.runtime import geometry as G
from mvoformer.runtime.camera import parse_intrinsics
from mvoformer.runtime.errors import InputError
from mvoformer.runtime.frames import FrameSource
from mvoformer.runtime.gt_steps import GroundTruthSteps, require_common_timestamps
from mvoformer.runtime.model_dir import DEFAULT_MODEL_DIR
from mvoformer.runtime.pose_chain import ScaleMode
from mvoformer.runtime.run.inputs import open_input
from mvoformer.runtime.run.options import RunOptions
from mvoformer.runtime.run.outputs import MotionWriter, default_output, read_motions
from mvoformer.runtime.run.plan import plan
from mvoformer.runtime.run.report import Progress, RunResult, format_summary, stage_table, warnings_to_stderr
from mvoformer.runtime.trajectory import OutputFormat, Trajectory


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_on_a_terminal_redraws_one_line():
    clock, term = Clock(), Terminal()
    p = Progress(100, term, clock=clock)
    clock.now = 0.05
    p.update(1)
    assert term.getvalue() == ""  # not before the first refresh interval
    clock.now = 2.0
    p.update(50)
    assert term.getvalue() == "\rframe 50/100 (50%)  25.0 FPS, 0:02 elapsed, eta 0:02"
    clock.now = 2.01
    p.update(51)  # within 0.1 s of the last draw: nothing
    p.close()
    assert term.getvalue().endswith("\r" + " " * len("frame 50/100 (50%)  25.0 FPS, 0:02 elapsed, eta 0:02") + "\r")


def test_progress_off_a_terminal_writes_plain_lines():
    clock, log = Clock(), io.StringIO()
    p = Progress(None, log, interval=30.0, clock=clock)
    for t, n in ((10.0, 100), (31.0, 310), (40.0, 400), (61.0, 610)):
        clock.now = t
        p.update(n)
    p.close()
    assert log.getvalue() == "frame 310  10.0 FPS, 0:31 elapsed\nframe 610  10.0 FPS, 1:01 elapsed\n"
    assert "\r" not in log.getvalue()


def test_warnings_clear_the_progress_line_and_are_not_repeated(capsys):
    clock, term = Clock(), Terminal()
    progress = Progress(10, term, clock=clock)
    clock.now = 1.0
    progress.update(3)
    with warnings_to_stderr(progress):
        log = logging.getLogger("mvoformer")
        log.warning("device 'cuda' asked for")
        log.warning("device 'cuda' asked for")
        log.info("image names are not timestamps")
    assert capsys.readouterr().err == "warning: device 'cuda' asked for\nnote: image names are not timestamps\n"
    assert term.getvalue().endswith("\r")  # cleared before the warning
    assert not any(type(h).__name__ == "WarningHandler" for h in logging.getLogger("mvoformer").handlers)


def test_summary_and_stage_table():
    result = RunResult(frames=11, motions=10, skipped=1, seconds=2.0, interrupted=True)
    text = format_summary(result, {"preprocess": 0.11, "decoder": 1.0}, {"preprocess": 11, "decoder": 10},
                          trajectory="t.txt", motions="m.txt", gt_unmatched=2)
    lines = text.splitlines()
    assert lines[0] == "frames:        11 tracked, 10 motions, 1 corrupt frame skipped (interrupted)"
    assert lines[1] == "time:          2.00 s, 5.50 FPS overall"
    assert "2 pair(s) had no ground-truth pose within 0.01 s" in lines[2]
    assert lines[3:5] == ["trajectory:    t.txt (11 poses)", "motions:       m.txt (10 lines)"]
    assert stage_table({"decoder": 1.0, "preprocess": 0.11}, {"decoder": 10, "preprocess": 11})[1:] == [
        "preprocess          11     0.110     10.00     100.0", "decoder             10     1.000    100.00      10.0"]


def test_ground_truth_steps_match_by_timestamp_and_bridge_gaps():
    stamps = np.array([0.0, 0.1, 0.2, 0.3, 0.7, 0.8])  # a gap between 0.3 and 0.7
    positions = np.array([[0, 0, 0], [1, 0, 0], [1, 2, 0], [1, 2, 2], [1, 2, 6], [1, 2, 7]], dtype=np.float64)
    rot = G.rotvec_to_matrix(np.random.default_rng(0).normal(size=(6, 3)))
    steps = GroundTruthSteps(Trajectory(G.se3(rot, positions), stamps, "camera"), t_max_diff=0.01)
    assert steps.length(0.0, 0.105) == pytest.approx(1.0)  # 0.105 is within 0.01 s of 0.1
    assert steps.length(0.1, 0.2) == pytest.approx(2.0)  # the distance, whatever the rotations
    assert steps.length(0.2, 0.5) == pytest.approx(2.0) and steps.unmatched == 1  # no GT at 0.5: previous length
    assert steps.length(0.7, 0.8) == pytest.approx(1.0)
    fresh = GroundTruthSteps(Trajectory(G.se3(rot, positions), stamps, "camera"))
    # nothing matched yet: the median GT speed (10 m/s) times the time difference
    assert fresh.length(0.45, 0.55) == pytest.approx(1.0) and fresh.unmatched == 1


def test_common_timestamps():
    gt = Trajectory(np.tile(np.eye(4), (4, 1, 1)), [1.0, 2.0, 3.0, 4.0])
    assert require_common_timestamps(gt, np.array([1.0, 2.005, 3.5]), 0.01, "gt.txt") == 2
    with pytest.raises(InputError, match=r"gt.txt: only one common timestamp within 0.01 s"):
        require_common_timestamps(gt, np.array([1.0, 2.5]), 0.01, "gt.txt")
    with pytest.raises(InputError, match=r"no common timestamps .* frames span \[10.000000, 11.000000\] s"):
        require_common_timestamps(gt, np.array([10.0, 11.0]), 0.01, "gt.txt")


def test_default_output(tmp_path, monkeypatch):
    (tmp_path / "seq").mkdir()
    monkeypatch.chdir(tmp_path)
    assert str(default_output("videos/drive.MP4")) == "drive_traj.txt"
    assert str(default_output("seq")) == str(default_output("seq/")) == "seq_traj.txt"
    assert str(default_output("seq/*.png")) == "seq_traj.txt"
    assert str(default_output("*.png")) == f"{tmp_path.name}_traj.txt"


@pytest.mark.parametrize("folder, name", [
    ("kitti/00/image_2", "00_image_2"), ("kitti/01/image_2", "01_image_2"), ("kitti/00/image_3", "00_image_3"),
    ("V1_01/mav0/cam0/data", "V1_01_mav0_cam0_data"), ("rgbd_dataset_freiburg1_xyz/rgb", "rgbd_dataset_freiburg1_xyz_rgb"),
    ("kitti/00", "00"), ("P001/image_left", "P001_image_left"),
])
def test_default_names_come_from_the_sequence_not_the_camera_folder(tmp_path, monkeypatch, folder, name):
    (tmp_path / folder).mkdir(parents=True)
    monkeypatch.chdir(tmp_path)
    assert str(default_output(folder)) == str(default_output(f"{folder}/*.png")) == f"{name}_traj.txt"


def test_motion_writer_round_trip(tmp_path):
    motions = np.random.default_rng(1).normal(scale=0.1, size=(5, 6))
    with MotionWriter(tmp_path / "m.txt", ["run header", "two\nlines", "# commented"]) as writer:
        for m in motions:
            writer.write(m)
    assert writer.count == 5
    text = (tmp_path / "m.txt").read_text()
    assert text.startswith("# run header\n# two\n# lines\n# commented\n# tx ty tz rx ry rz")
    np.testing.assert_allclose(read_motions(tmp_path / "m.txt"), motions, rtol=1e-9)


def test_header_names_input_model_scale_and_convention(tmp_path):
    """The plan describes its run: the bundled model on a 640x480 image folder."""
    for i in range(4):
        cv2.imwrite(str(tmp_path / f"{i:06d}.png"), np.full((480, 640), 10 * i, np.uint8))
    run = plan(RunOptions(str(tmp_path), intrinsics="500,500,320,240", distortion="0.1,0,0,0", stride=2,
                          output=tmp_path / "t.txt", fmt=OutputFormat.KITTI, scale=ScaleMode.UNIT))
    assert run.header()[1:] == [
        f"input: {tmp_path} (images, 640x480 frames, start 0, stride 2); timestamps: frame index / 30 fps, assumed: "
        "the image names are not timestamps (set --fps)",
        f"model: {DEFAULT_MODEL_DIR} (flow_only, dis flow, input 320x240)",
        "intrinsics: fx 500 fy 500 cx 320 cy 240 (pixels of the input frames); distortion: 0.1,0,0,0; resize: cover",
        "scale: unit: every step has length 1",
        "backend: ba: sliding-window bundle adjustment over flow tracks (GTSAM), 6 keyframes; a pose is final 5 "
        "keyframes after its own, at most 40 frames later",
        "poses: camera-to-world, first pose identity, camera convention (x right, y down, z forward)",
        "format: kitti: 3x4 row-major camera-to-world, no timestamps",
    ]


def test_path_frame_source(tmp_path):
    paths = []
    for i in range(6):
        paths.append(tmp_path / f"f{i}.png")
        cv2.imwrite(str(paths[-1]), np.full((8, 8), 10 * i, np.uint8))
    paths[3].write_bytes(b"broken")
    src = FrameSource.from_paths(paths, [0.5 * i for i in range(6)], start=1, stride=2, max_frames=2)
    frames = list(src)
    assert [f.index for f in frames] == [1, 5] and [f.timestamp for f in frames] == [0.5, 2.5]
    assert src.skipped == 1 and len(src) == 2
    with pytest.raises(InputError, match="--stride must be at least 1"):
        FrameSource.from_paths(paths, [0.0] * 6, stride=0)


def test_ground_truth_without_timestamps_takes_the_frame_clock(tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    for i in range(4):
        cv2.imwrite(str(folder / f"{1000 + 2 * i}.png"), np.zeros((8, 8), np.uint8))  # names are seconds
    (tmp_path / "gt.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" * 4)  # KITTI: one pose per frame
    src = open_input(str(folder), intrinsics="4,4,4,4", gt=str(tmp_path / "gt.txt"))
    np.testing.assert_array_equal(src.ground_truth.timestamps, [1000.0, 1002.0, 1004.0, 1006.0])
    np.testing.assert_array_equal(src.planned_timestamps(), [1000.0, 1002.0, 1004.0, 1006.0])


def test_calibration_file_gives_intrinsics_and_distortion(tmp_path):
    calib = tmp_path / "calib.txt"
    calib.write_text("# fx fy cx cy k1 k2 p1 p2\n458.654 457.296 367.215 248.375 -0.28 0.07 0.0002 0.00002\n")
    k, dist = parse_intrinsics(str(calib))
    assert k.as_tuple() == (458.654, 457.296, 367.215, 248.375)
    assert dist == (-0.28, 0.07, 0.0002, 0.00002)
    calib.write_text("320 320 160 120\n")
    assert parse_intrinsics(str(calib)) == (parse_intrinsics("320,320,160,120")[0], None)
    calib.write_text("320 320 160\n")
    with pytest.raises(InputError, match="calib.txt needs 4 or 8 or 9"):
        parse_intrinsics(str(calib))


def test_calibration_file_distortion_conflicts_with_option(tmp_path):
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(3):
        cv2.imwrite(str(frames / f"{i:06d}.png"), np.full((40, 60), 10 * i, np.uint8))
    calib = tmp_path / "calib.txt"
    calib.write_text("50 50 30 20 0.1 0.0 0.0 0.0\n")
    src = open_input(str(frames), intrinsics=str(calib))
    assert src.distortion == (0.1, 0.0, 0.0, 0.0)
    with pytest.raises(InputError, match="holds distortion too"):
        open_input(str(frames), intrinsics=str(calib), distortion="0,0,0,0")
