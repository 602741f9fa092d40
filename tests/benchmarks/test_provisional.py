"""benchmarks/provisional.py: its provisional poses are what `Odometry.latest` gives in the runtime after
each frame, its final ones the runtime's, and its command writes the record."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from mvoformer.runtime.model_dir import load_model_dir
from mvoformer.runtime.odometry import Odometry

from benchmarks import backend_sensitivity as bs
from benchmarks import provisional as pv
from benchmarks._accuracy_sequences import render_synthetic
from benchmarks._common import SHARED_DATA


def test_the_replayed_provisional_poses_are_the_runtime_s_latest():
    seq = render_synthetic(0, 14, (240, 320))
    spec = load_model_dir(None)
    records = bs.record_sequence(seq, spec, threads=2)
    vo = Odometry(spec, intrinsics=seq.intrinsics, threads=2)
    latest, final = [], []
    for image, stamp in zip(seq.frames, seq.timestamps):
        final += vo.track(image, float(stamp))
        latest.append(vo.latest().matrix)
    final += vo.finish()
    provisional, replayed, seconds = pv.provisional_and_final(records)
    assert np.array_equal(provisional, np.stack(latest)) and len(seconds) == len(seq)
    assert np.array_equal(replayed, np.stack([p.matrix for p in final]))
    assert not np.array_equal(provisional, replayed)  # the window moved some poses after their frame came


@pytest.mark.skipif(not (SHARED_DATA / "kitti_seq1").is_dir(), reason="../shared/data/kitti_seq1 is not here")
def test_the_command_on_a_real_clip(tmp_path):
    out = tmp_path / "record.json"
    result = CliRunner().invoke(pv.app, ["--clip", str(SHARED_DATA / "kitti_seq1"), "--skip-shared",
                                         "--synthetic-sequences", "0", "--max-frames", "20", "--json", str(out)])
    assert result.exit_code == 0, result.output
    clip = json.loads(out.read_text())["clips"]["kitti_seq1"]
    assert set(clip) == {"provisional", "final", "raw", "apart_steps", "latest_ms"}
    # behind the window even the provisional poses are far better than the network's motions chained
    assert clip["provisional"]["ate_sim3_m"] < 0.5 * clip["raw"]["ate_sim3_m"], clip
    assert 0 < clip["latest_ms"]["median"] and "kitti_seq1: ATE provisional" in result.output
