"""onnxruntime sessions are opened once per graph file, providers and thread count in a process (a batch
worker runs many sequences); another thread count or a rewritten file opens new ones."""

from __future__ import annotations

import os
import shutil

from mvoformer.runtime.model_dir import DEFAULT_MODEL_DIR, load_model_dir
from mvoformer.runtime.motion.network import NetworkMotion


def test_sessions_are_shared_until_the_file_or_the_threads_change(tmp_path):
    shutil.copytree(DEFAULT_MODEL_DIR, tmp_path / "model")
    spec = load_model_dir(tmp_path / "model")
    first, again = NetworkMotion(spec, "cpu", 1), NetworkMotion(spec, "cpu", 1)
    assert first.sessions.keys() == again.sessions.keys() and all(
        first.sessions[g] is again.sessions[g] for g in first.sessions)
    assert all(NetworkMotion(spec, "cpu", 2).sessions[g] is not first.sessions[g] for g in first.sessions)
    for path in spec.graphs.values():
        stat = os.stat(path)
        os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))  # re-exported in place
    assert all(NetworkMotion(spec, "cpu", 1).sessions[g] is not first.sessions[g] for g in first.sessions)
