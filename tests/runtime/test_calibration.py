"""Calibration files as DPVO, DROID-SLAM and KITTI write them: one line of 4/8/9/12 numbers, or P0..P3 rows."""

from __future__ import annotations

import pytest

from mvoformer.runtime.calibration import camera_of_folder, read_calibration
from mvoformer.runtime.camera import Intrinsics, parse_intrinsics
from mvoformer.runtime.errors import InputError

# KITTI odometry's rectified cameras share fx, fy, cy; here P2 differs so that the row matters.
ROWS = {0: (707.0912, 601.8873, 183.1104), 1: (707.0912, 601.8873, 183.1104), 2: (718.856, 607.1928, 185.2157),
        3: (718.856, 607.1928, 185.2157)}


def projection(f, cx, cy, tx=0.0):
    return [f, 0, cx, tx, 0, f, cy, 0, 0, 0, 1, 0]


def kitti_calib(path, labelled=True, rows=ROWS):
    lines = [(f"P{i}: " if labelled else "") + " ".join(f"{v:.12e}" for v in projection(*row, -379.8 * i))
             for i, row in rows.items()]
    path.write_text("\n".join(lines + (["Tr: " + " ".join(["0"] * 12)] if labelled else [])) + "\n")
    return path


@pytest.mark.parametrize("labelled", [True, False])
def test_kitti_calib_row_by_option_or_by_folder(tmp_path, labelled):
    calib = kitti_calib(tmp_path / "calib.txt", labelled)
    f, cx, cy = ROWS[2]
    assert read_calibration(calib, row=2) == ((f, f, cx, cy), None)
    assert read_calibration(calib, folder_camera=camera_of_folder(tmp_path / "image_2")) == ((f, f, cx, cy), None)
    f0, cx0, cy0 = ROWS[0]
    assert read_calibration(calib, row=0, folder_camera=2) == ((f0, f0, cx0, cy0), None)  # the option wins
    with pytest.raises(InputError, match=r"its projection rows differ in their intrinsics: name the camera's row "
                                         r"with --calib-row \(0, 1, 2, 3\)"):
        read_calibration(calib)
    with pytest.raises(InputError, match=r"--calib-row 7: .* has rows P0, P1, P2, P3"):
        read_calibration(calib, row=7)


def test_kitti_rows_that_agree_need_no_choice(tmp_path):
    calib = kitti_calib(tmp_path / "calib.txt", rows={i: ROWS[0] for i in range(4)})
    f, cx, cy = ROWS[0]
    assert parse_intrinsics(str(calib)) == (Intrinsics(f, f, cx, cy), None)


def test_kitti_calib_errors_name_the_line(tmp_path):
    calib = tmp_path / "calib.txt"
    calib.write_text("P0: 1 2 3\n")
    with pytest.raises(InputError, match=r"calib.txt:1: a projection row needs 12 numbers, got 3"):
        read_calibration(calib)
    calib.write_text("P0: " + " ".join(["x"] * 12) + "\n")
    with pytest.raises(InputError, match=r"calib.txt:1 must be numbers"):
        read_calibration(calib)


def test_droid_twelve_numbers_are_intrinsics_and_eight_coefficients(tmp_path):
    calib = tmp_path / "calib.txt"
    calib.write_text("458.654 457.296 367.215 248.375 -0.28 0.07 0.0002 0.00002 0.01 0.001 0.002 0.003\n")
    k, dist = parse_intrinsics(str(calib))
    assert k == Intrinsics(458.654, 457.296, 367.215, 248.375)
    assert dist == (-0.28, 0.07, 0.0002, 0.00002, 0.01, 0.001, 0.002, 0.003)


def test_one_line_formats_and_their_errors(tmp_path):
    calib = tmp_path / "calib.txt"
    calib.write_text("# fx fy cx cy\n320 320 160 120\n")
    assert parse_intrinsics(str(calib)) == (Intrinsics(320, 320, 160, 120), None)
    calib.write_text("320 320 160 120 0.1 0 0 0 0.01\n")
    assert parse_intrinsics(str(calib))[1] == (0.1, 0, 0, 0, 0.01)
    calib.write_text("320 320 160 120 1 2\n")
    with pytest.raises(InputError, match=r"needs 4 or 8 or 9 or 12 numbers .* got 6"):
        parse_intrinsics(str(calib))
    one_line = tmp_path / "one_line.txt"
    one_line.write_text("320 320 160 120\n")
    with pytest.raises(InputError, match="--calib-row 2 names a KITTI projection row"):
        parse_intrinsics(str(one_line), row=2)
    with pytest.raises(InputError, match="--calib-row needs a calibration file"):
        parse_intrinsics("320,320,160,120", row=2)
    calib.write_text("320 320 160 120 0 0 5 0\n")
    with pytest.raises(InputError, match=r"the distortion of .*calib.txt: p1 = 5 is beyond any lens"):
        parse_intrinsics(str(calib))


def test_camera_of_folder():
    assert [camera_of_folder(p) for p in ("seq/image_2", "image_0", "image_left", "rgb")] == [2, 0, None, None]
