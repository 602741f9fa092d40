"""The outputs' rule (runtime.output_paths): writable now, distinct, never a file the command reads, compared by
resolved path and by inode; '-' only where allowed; nothing created or changed by the check."""

from __future__ import annotations

import os

import pytest

from mvoformer.runtime.errors import InputError
from mvoformer.runtime.output_paths import check_outputs, check_writable


@pytest.fixture
def files(tmp_path):
    (tmp_path / "gt.txt").write_text("ground truth\n")
    (tmp_path / "frames").mkdir()
    (tmp_path / "frames" / "000000.png").write_bytes(b"png")
    (tmp_path / "old.txt").write_text("keep")
    return tmp_path


def snapshot(folder):
    return {str(p.relative_to(folder)): p.read_bytes() if p.is_file() else None for p in sorted(folder.rglob("*"))}


def test_writable_probe_leaves_nothing(tmp_path):
    check_writable(tmp_path / "new.txt", "--output")
    assert not (tmp_path / "new.txt").exists()
    (tmp_path / "old.txt").write_text("keep")
    check_outputs({"--output": tmp_path / "old.txt", "--motions": None, "--plot": tmp_path / "p.png"})
    assert snapshot(tmp_path) == {"old.txt": b"keep"}


@pytest.mark.parametrize("name", ["gt.txt", "frames/000000.png", "frames/../gt.txt", "./frames/000000.png"])
def test_an_output_on_a_file_read_is_refused(files, name):
    reads = {"the --gt file": [files / "gt.txt"], "a frame of the input": [files / "frames" / "000000.png"]}
    before = snapshot(files)
    with pytest.raises(InputError, match=r"--output .* is (the --gt file|a frame of the input): an output never "
                                         "replaces what the command reads"):
        check_outputs({"--output": files / name}, reads)
    assert snapshot(files) == before


def test_links_to_a_file_read_are_the_file(files):
    reads = {"the --gt file": [files / "gt.txt"]}
    (files / "soft.txt").symlink_to(files / "gt.txt")
    os.link(files / "gt.txt", files / "hard.txt")
    (files / "linked").symlink_to(files)
    for name in ("soft.txt", "hard.txt", "linked/gt.txt"):
        with pytest.raises(InputError, match="is the --gt file"):
            check_outputs({"--json": files / name}, reads)
    # a read file given through a link is found from the output's real name as well
    with pytest.raises(InputError, match="is the --gt file"):
        check_outputs({"--json": files / "gt.txt"}, {"the --gt file": [files / "soft.txt"]})


def test_two_outputs_on_one_file_are_refused(files):
    os.link(files / "old.txt", files / "other.txt")
    cases = [(files / "a.txt", files / "x" / ".." / "a.txt"), (files / "old.txt", files / "other.txt")]
    for first, second in cases:
        with pytest.raises(InputError, match="--output and --motions are the same file"):
            check_outputs({"--output": first, "--motions": second})


def test_standard_output_only_where_allowed(files):
    allowed = ("--output", "--motions")
    check_outputs({"--output": "-", "--motions": files / "m.txt"}, to_stdout=allowed)
    with pytest.raises(InputError, match="--output and --motions both go to standard output"):
        check_outputs({"--output": "-", "--motions": "-"}, to_stdout=allowed)
    with pytest.raises(InputError, match="--plot -: this output cannot go to standard output"):
        check_outputs({"--plot": "-"}, to_stdout=allowed)
    assert not (files / "-").exists()


def test_folders_fifos_and_devices(files):
    with pytest.raises(InputError, match="is a folder, not a file name"):
        check_outputs({"--output": files / "frames"})
    with pytest.raises(InputError, match="the folder .* does not exist"):
        check_outputs({"--output": files / "no" / "t.txt"})
    os.mkfifo(files / "fifo")
    with pytest.raises(InputError, match="fifo is not a regular file"):  # opening it would block
        check_outputs({"--output": files / "fifo"})
    check_outputs({"--output": os.devnull, "--motions": os.devnull})  # /dev/null takes any number of outputs


def test_plot_names_an_image_type(files):
    with pytest.raises(InputError, match="OpenCV cannot write this image type"):
        check_outputs({"--plot": files / "p.xyz"})
