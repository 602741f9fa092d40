"""--out: a sequence's folder appears whole (one rename), and a rerun keeps it only for the same job."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from mvoformer.runtime.batch.layout import OutputFolder, job_key
from mvoformer.runtime.errors import InputError
from mvoformer.runtime.providers import Device
from mvoformer.runtime.run.options import RunOptions

OPTIONS = RunOptions(input="/data/clip.mp4", intrinsics="500,500,320,240", max_frames=10)


def test_the_key_holds_what_the_outputs_depend_on():
    key = job_key(OPTIONS, "m1")
    assert key == job_key(replace(OPTIONS, threads=4, device=Device.CPU, output=Path("x.txt")), "m1")
    assert key != job_key(replace(OPTIONS, max_frames=11), "m1")
    assert key != job_key(OPTIONS, "m2")  # another model behind the same path
    assert json.loads(json.dumps(key)) == key  # compared with the one read back from summary.json


def commit(folder: OutputFolder, name: str, key: dict, **files: bytes) -> None:
    folder.commit(name, {"name": name, "status": "done", "job": key, "files": {f: f for f in files}}, files)


def test_commit_then_kept_for_the_same_job_only(tmp_path):
    folder, key = OutputFolder(tmp_path / "out"), job_key(OPTIONS, "m1")
    commit(folder, "clip", key, **{"trajectory.txt": b"poses"})
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["clip"]
    assert folder.kept("clip", key)["job"] == key
    assert folder.kept("clip", job_key(replace(OPTIONS, stride=2), "m1")) is None
    assert folder.kept("other", key) is None
    (tmp_path / "out" / "clip" / "trajectory.txt").unlink()  # a file the summary lists is gone: incomplete
    assert folder.kept("clip", key) is None


def test_a_commit_replaces_what_was_there_and_a_leftover_is_discarded(tmp_path):
    folder, key = OutputFolder(tmp_path), job_key(OPTIONS, "m1")
    commit(folder, "clip", key, **{"old.txt": b"1"})
    commit(folder, "clip", key, **{"new.txt": b"2"})
    assert sorted(p.name for p in (tmp_path / "clip").iterdir()) == ["new.txt", "summary.json"]
    (tmp_path / ".other.partial").mkdir()  # a run stopped while writing 'other'
    folder.discard_partial("other")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip"]


def test_out_must_be_a_folder(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="is a file, not a folder"):
        OutputFolder(tmp_path / "file")
