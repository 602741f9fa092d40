"""mvo-batch's INPUTS -> sequences: videos, folders, globs, list files, dataset roots; names; one-line errors.
Listing opens no frame, so empty files stand in for videos."""

from __future__ import annotations

import os

import pytest

from mvoformer.runtime.batch.inputs import list_sequences
from mvoformer.runtime.batch.sequence import Sequence
from mvoformer.runtime.datasets import DatasetKind
from mvoformer.runtime.errors import InputError


def touch(*paths):
    for p in paths:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b"")


def test_videos_folders_and_globs(tmp_path):
    touch(tmp_path / "v" / "x2.mp4", tmp_path / "v" / "x10.avi", tmp_path / "v" / "notes.md",
          tmp_path / "imgs" / "000001.png", tmp_path / "imgs" / "000000.png", tmp_path / "g" / "0.jpg",
          tmp_path / "w" / "u.mkv", tmp_path / "w" / "t.mov")
    found = list_sequences([str(tmp_path / "v"), str(tmp_path / "imgs"), str(tmp_path / "g" / "*.jpg"),
                            str(tmp_path / "w" / "*")])
    assert found == [Sequence("x2", str(tmp_path / "v" / "x2.mp4")),  # natural order: x2 before x10
                     Sequence("x10", str(tmp_path / "v" / "x10.avi")),
                     Sequence("imgs", str(tmp_path / "imgs")),  # a folder of images is one sequence
                     Sequence("g", str(tmp_path / "g" / "*.jpg")),  # so is a glob of images (mvo-run's meaning)
                     Sequence("t", str(tmp_path / "w" / "t.mov")),  # a glob of videos: one each
                     Sequence("u", str(tmp_path / "w" / "u.mkv"))]


def test_relative_inputs_become_absolute_and_symlinks_stay_themselves(tmp_path, monkeypatch):
    touch(tmp_path / "clip.mp4")
    (tmp_path / "copy.mp4").symlink_to(tmp_path / "clip.mp4")
    monkeypatch.chdir(tmp_path)
    assert list_sequences(["clip.mp4", "copy.mp4"]) == [Sequence("clip", str(tmp_path / "clip.mp4")),
                                                        Sequence("copy", str(tmp_path / "copy.mp4"))]


def test_names_tell_apart_sequences_that_share_one(tmp_path):
    touch(tmp_path / "a" / "day" / "clip.mp4", tmp_path / "b" / "day" / "clip.mp4", tmp_path / "c" / "clip.mp4",
          tmp_path / "d" / "clip.mp4", tmp_path / "d" / "clip.avi")
    names = [s.name for s in list_sequences([str(tmp_path / p) for p in
                                             ("a/day/clip.mp4", "b/day/clip.mp4", "c/clip.mp4", "d")])]
    assert names == ["a_day_clip", "b_day_clip", "c_clip", "d_clip", "d_clip-2"]


def test_a_text_list_and_a_csv_list(tmp_path):
    d = tmp_path / "data"
    touch(d / "one.mp4", d / "cam.txt", d / "gt.txt", tmp_path / "two.mp4")
    (d / "list.txt").write_text("# path intrinsics gt\n\none.mp4 cam.txt gt.txt\n"
                                "'with space.mp4' 500,500,320,240\nframes/ -  gt.txt\n")
    (tmp_path / "fleet.csv").write_text('path,intrinsics,gt\ntwo.mp4,"500,500,320,240",\n/abs/three.mp4\n')
    assert list_sequences([str(d / "list.txt"), str(tmp_path / "fleet.csv")]) == [
        Sequence("one", str(d / "one.mp4"), str(d / "cam.txt"), str(d / "gt.txt")),  # files: absolute
        Sequence("with_space", str(d / "with space.mp4"), "500,500,320,240"),  # numbers: as written
        Sequence("frames", str(d / "frames"), None, str(d / "gt.txt")),  # '-': the command's --intrinsics
        Sequence("two", str(tmp_path / "two.mp4"), "500,500,320,240"),  # relative to the list's folder
        Sequence("three", "/abs/three.mp4")]  # not opened here: a missing entry is its sequence's error


@pytest.mark.parametrize("text,message", [
    ("one.mp4\none.mp4 1,2,3,4 gt.txt extra\n", "list.txt:2: a line is 'path intrinsics gt'"),
    ("# nothing\n", "list.txt: lists no sequence"),
    ("one.mp4 'unclosed\n", "list.txt:1: No closing quotation"),
    ("one.mp4\n./one.mp4\n", "one.mp4 is listed twice (entries 1 and 2)"),
])
def test_list_file_errors_are_one_line(tmp_path, text, message):
    (tmp_path / "list.txt").write_text(text)
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        list_sequences([str(tmp_path / "list.txt")])


def test_inputs_that_give_no_sequence(tmp_path):
    touch(tmp_path / "empty" / "notes.md")
    for item, message in ((tmp_path / "gone.mp4", "input not found"), (tmp_path / "*.mkv", "nothing matches"),
                          (tmp_path / "empty", "no images or videos")):
        with pytest.raises(InputError, match=message):
            list_sequences([str(item)])


def test_dataset_roots_give_every_sequence_of_the_layout(shared_data):
    """The shared data folder holds one sequence of each of three layouts (and evo's reference files)."""
    for kind, name in ((DatasetKind.KITTI, "kitti_seq1"), (DatasetKind.TUM, "rgbd_dataset_freiburg1_rpy_150"),
                       (DatasetKind.EUROC, "euroc_v101_micro")):
        assert list_sequences([str(shared_data)], kind) == [Sequence(name, os.path.abspath(shared_data / name))]
    with pytest.raises(InputError, match="no tartanair sequence folder at or below"):
        list_sequences([str(shared_data)], DatasetKind.TARTANAIR)


def test_kitti_official_layout_takes_poses_from_beside_sequences(tmp_path):
    """dataset/sequences/NN with dataset/poses/NN.txt where it exists (the test split has none)."""
    root = tmp_path / "dataset"
    for nn in ("00", "11"):
        (root / "sequences" / nn / "image_2").mkdir(parents=True)
    touch(root / "poses" / "00.txt")
    assert list_sequences([str(root)], DatasetKind.KITTI) == [
        Sequence("00", str(root / "sequences" / "00"), gt=str(root / "poses" / "00.txt")),
        Sequence("11", str(root / "sequences" / "11"))]


def test_a_symlinked_folder_is_named_by_its_link(tmp_path):
    (tmp_path / "frames").mkdir()
    touch(tmp_path / "frames" / "0.png")
    for i in range(2):
        (tmp_path / f"copy_{i}").symlink_to(tmp_path / "frames", target_is_directory=True)
    assert [s.name for s in list_sequences([str(tmp_path / "copy_0"), str(tmp_path / "copy_1")])] == \
        ["copy_0", "copy_1"]
