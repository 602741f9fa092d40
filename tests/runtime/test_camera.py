"""What cameras have: intrinsics and distortion beyond any camera are refused in one line, lists have no empty
items, and a principal point far from the image centre is warned of."""

from __future__ import annotations

import pytest

from mvoformer.runtime.camera import Intrinsics, check_intrinsics, parse_distortion, parse_intrinsics
from mvoformer.runtime.errors import InputError


@pytest.mark.parametrize("text, fragment", [
    ("364,,368,165,114", "--intrinsics has an empty item: '364,,368,165,114'"),
    ("364,368,165,", "has an empty item"),
    (",364,368,165,114", "has an empty item"),
    ("364, 368 ,165,114", None),  # spaces around the commas are fine
    ("364 368 165 114", None),  # and a whitespace-separated list
    ("364,368,165,1e400", "must be finite numbers"),
])
def test_number_lists(text, fragment):
    if fragment is None:
        assert parse_intrinsics(text)[0] == Intrinsics(364, 368, 165, 114)
    else:
        with pytest.raises(InputError, match=fragment):
            parse_intrinsics(text)


@pytest.mark.parametrize("k, fragment", [
    (Intrinsics(1e-300, 1e-300, 160, 120), "fx=1e-300 pixels gives a 320x240 image a 180 degree field of view"),
    (Intrinsics(1e30, 1e30, 160, 120), "fx=1e+30 pixels"),
    (Intrinsics(15, 300, 160, 120), "fx=15 pixels"),  # 0.05 x 320 = 16 is the least
    (Intrinsics(300, 3e6, 160, 120), "fy=3e+06 pixels"),
    (Intrinsics(300, 1300, 160, 120), "fy / fx = 4.33: pixels that far from square are no camera's"),
])
def test_focal_lengths_no_camera_has(k, fragment):
    with pytest.raises(InputError, match=fragment.replace("(", r"\(").replace("+", r"\+")):
        check_intrinsics(k, 320, 240)


def test_focal_lengths_at_the_bounds_pass():
    check_intrinsics(Intrinsics(16, 16, 160, 120), 320, 240)
    check_intrinsics(Intrinsics(320000, 320000, 160, 120), 320, 240)


@pytest.mark.parametrize("text, fragment", [
    ("1e30,0,0,0", "--distortion: k1 = 1e\\+30 is beyond any lens"),
    ("0,0,2,0", "p1 = 2 is beyond any lens"),
    ("0,0,0,0,0,0,0,-5000", "k6 = -5000 is beyond any lens"),
    ("0,0,0,0,0,0", "--distortion needs 4 or 5 or 8 comma-separated numbers, got 6"),
    ("0.1,,0,0", "--distortion has an empty item"),
])
def test_distortion_no_lens_has(text, fragment):
    with pytest.raises(InputError, match=fragment):
        parse_distortion(text)


def test_distortion_of_real_lenses_passes():
    assert parse_distortion("-0.28340811,0.07395907,0.00019359,1.76187114e-05") == (
        -0.28340811, 0.07395907, 0.00019359, 1.76187114e-05)
    assert len(parse_distortion("0.26,-0.95,-0.005,0.003,1.16,20,-3,10")) == 8


def test_principal_point_far_from_the_centre_is_warned_of(caplog):
    with caplog.at_level("WARNING", logger="mvoformer"):
        check_intrinsics(Intrinsics(300, 300, 160, 120), 320, 240)
        assert caplog.messages == []
        check_intrinsics(Intrinsics(300, 300, 300, 120), 320, 240)
    assert caplog.messages == ["intrinsics: the principal point (300, 120) is far from the centre (160, 120) of the "
                               "320x240 frames: are they for another image size or crop?"]
