"""Frame sources: videos, folders and globs, their timestamps, stride/start/max and corrupt frames."""

import cv2
import numpy as np
import pytest

from mvoformer.runtime.frames import DEFAULT_FPS, FrameSource, FrameTimes, name_timestamps
from mvoformer.runtime.errors import InputError


def write_video(path, n=8, fps=10.0, size=(48, 64)):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (size[1], size[0]))
    for i in range(n):
        w.write(np.full((*size, 3), i * 25, np.uint8))
    w.release()
    return path


def write_images(folder, names, size=(20, 30)):
    folder.mkdir(exist_ok=True)
    for i, name in enumerate(names):
        cv2.imwrite(str(folder / name), np.full(size, i * 10, np.uint8))
    return folder


def test_video_timestamps_from_container(tmp_path):
    src = FrameSource(str(write_video(tmp_path / "v.mp4", n=8, fps=10.0)))
    frames = list(src)
    assert len(frames) == len(src) == 8
    np.testing.assert_allclose([f.timestamp for f in frames], np.arange(8) / 10.0, atol=1e-9)
    assert frames[3].image.shape == (48, 64, 3)
    assert src.rate == pytest.approx(10.0) and FrameSource(src.source, fps=4.0).rate == 4.0  # --fps wins


def test_video_start_stride_max(tmp_path):
    src = FrameSource(str(write_video(tmp_path / "v.mp4", n=10)), start=1, stride=3, max_frames=2)
    assert [f.index for f in src] == [1, 4]
    assert len(src) == 2


def test_folder_name_timestamps(tmp_path):
    ns = ["1403715273262142976.png", "1403715273312143104.png", "1403715273362142976.png"]
    frames = list(FrameSource(str(write_images(tmp_path / "euroc", ns))))
    np.testing.assert_allclose([f.timestamp for f in frames], [1403715273.262142976, 1403715273.312143104,
                                                               1403715273.362142976])
    assert frames[0].image.ndim == 2


def test_counting_names_are_indices():
    assert name_timestamps(["000000.png", "000001.png", "000002.png"], fps=10) == FrameTimes(
        [0.0, 0.1, 0.2], "frame index / 10 fps (--fps)")
    assert name_timestamps(["1305031102.175304.png", "1305031102.211214.png"], None) == FrameTimes(
        [1305031102.175304, 1305031102.211214], "image file names (seconds)")
    assert name_timestamps(["1403715273262142976.png", "1403715273312143104.png"], None).clock == \
        "image file names (nanoseconds)"
    assert name_timestamps(["a.png", "b.png"], fps=4).times == [0.0, 0.25]
    assumed = name_timestamps(["a.png", "b.png"], None)
    assert assumed == FrameTimes([0.0, 1 / DEFAULT_FPS], f"frame index / {DEFAULT_FPS:g} fps, assumed: the image "
                                 "names are not timestamps (set --fps)", DEFAULT_FPS)


def test_names_that_are_timestamps_say_fps_is_unused(caplog):
    with caplog.at_level("WARNING", logger="mvoformer"):
        assert name_timestamps(["1.5.png", "2.5.png"], fps=30).times == [1.5, 2.5]
    assert caplog.messages == ["--fps is not used: the image names are timestamps"]


def test_a_folder_named_like_an_image_is_no_frame(tmp_path):
    folder = write_images(tmp_path / "f", ["000000.png", "000001.png"])
    (folder / "000002.png").mkdir()
    (folder / "x.jpg").mkdir()
    assert [f.name for f in FrameSource(str(folder))] == ["000000.png", "000001.png"]
    assert [f.name for f in FrameSource(str(folder / "*.png"))] == ["000000.png", "000001.png"]


def test_damaged_png_is_skipped_without_libpng_output(tmp_path, capfd):
    folder = write_images(tmp_path / "d", ["0.png", "1.png"], size=(64, 96))
    cv2.imwrite(str(folder / "1.png"), np.random.default_rng(0).integers(0, 255, (64, 96, 3), dtype=np.uint8))
    data = bytearray((folder / "1.png").read_bytes())
    data[len(data) // 2] ^= 0xFF  # a bit flip inside the compressed data: libpng reports a CRC error itself
    (folder / "1.png").write_bytes(bytes(data))
    src = FrameSource(str(folder))
    assert [f.name for f in src] == ["0.png"] and src.skipped == 1
    assert "libpng" not in capfd.readouterr().err


def test_glob_and_natural_order(tmp_path):
    write_images(tmp_path / "g", ["f2.png", "f10.png", "f1.png", "notes.txt.png"])
    (tmp_path / "g" / "readme.txt").write_text("x")
    names = [f.name for f in FrameSource(str(tmp_path / "g" / "f*.png"))]
    assert names == ["f1.png", "f2.png", "f10.png"]


def test_corrupt_image_is_skipped_and_counted(tmp_path):
    folder = write_images(tmp_path / "c", ["0.png", "1.png", "2.png"])
    (folder / "1.png").write_bytes(b"\x89PNG broken")
    src = FrameSource(str(folder))
    assert [f.name for f in src] == ["0.png", "2.png"]
    assert src.skipped == 1


@pytest.mark.parametrize("make,msg", [
    (lambda p: str(p / "missing.mp4"), "not found"),
    (lambda p: (p / "x.mp4").write_bytes(b"garbage" * 100) and str(p / "x.mp4"), "cannot open video"),
    (lambda p: (p / "e").mkdir() or str(p / "e"), "no images"),
    (lambda p: str(p / "*.png"), "no image files match"),
])
def test_bad_inputs(tmp_path, make, msg):
    with pytest.raises(InputError, match=msg):
        FrameSource(make(tmp_path))


def test_bad_options(tmp_path):
    folder = write_images(tmp_path / "o", ["0.png"])
    for kw, msg in [({"stride": 0}, "stride"), ({"start": -1}, "start"), ({"max_frames": 0}, "max-frames")]:
        with pytest.raises(InputError, match=msg):
            FrameSource(str(folder), **kw)
