"""benchmarks/backend_sensitivity.py: its configurations parse strictly, and its replay of the recorded
inputs is the runtime's own back end, pose for pose."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from mvoformer.runtime.backend import Backend, make_stage
from mvoformer.runtime.backend.stage import BackendConfig
from mvoformer.runtime.model_dir import load_model_dir
from mvoformer.runtime.odometry import Odometry
from mvoformer.runtime.pose_chain import ScaleMode

from benchmarks import backend_sensitivity as bs
from benchmarks._accuracy_methods import run_baseline, score, track_all
from benchmarks._accuracy_sequences import render_synthetic
from benchmarks._common import SHARED_DATA


def test_configuration_fields_top_level_and_nested():
    config = bs.parse_config("window=8; adjustment.prior_len=1.5;tracks.lk_window=11;kf_parallax=12.5;"
                             "shared_landmarks=False")
    assert (config.window, config.kf_parallax, config.shared_landmarks) == (8, 12.5, False)
    assert config.adjustment.prior_len == 1.5 and config.tracks.lk_window == 11
    assert config.adjustment.sigma_px == BackendConfig().adjustment.sigma_px  # the rest untouched
    assert bs.parse_config("") == BackendConfig()


@pytest.mark.parametrize("spec, says", [("windw=8", "windw: not a field of BackendConfig"),
                                         ("adjustment.sigma=1.0", "sigma: not a field of WindowConfig"),
                                         ("solver.window=3", "'solver': not a group"),
                                         ("window=eight", "'eight' is neither a number nor true/false"),
                                         ("window", "expected name=value")])
def test_bad_configurations_are_named(spec, says):
    with pytest.raises(ValueError, match=says):
        bs.parse_config(spec)


def test_a_bad_configuration_is_one_line_before_any_work():
    result = CliRunner().invoke(bs.app, ["", "windw=8"])
    assert result.exit_code == 2
    assert result.output.strip().count("\n") == 0 and "windw" in result.output


@pytest.fixture(scope="module")
def recorded():
    seq = render_synthetic(0, 14, (240, 320))
    spec = load_model_dir(None)  # the bundled default model: the configuration the tool measures
    return seq, spec, bs.record_sequence(seq, spec, threads=2)


def test_replay_is_the_runtime_back_end(recorded):
    seq, spec, records = recorded
    vo = Odometry(spec, intrinsics=seq.intrinsics, threads=2, scale=ScaleMode.NETWORK, backend=Backend.BA)
    expected, _, _ = track_all(vo, seq)
    got = bs.replay(records, BackendConfig())
    assert len(records) == len(seq) and got.seconds > 0
    assert np.array_equal(got.trajectory.poses, expected.poses)
    assert np.array_equal(got.trajectory.timestamps, expected.timestamps)


def test_an_offset_starts_the_sequence_later(recorded):
    seq, _, records = recorded
    got = bs.replay(records, BackendConfig(), offset=4)
    assert len(got.trajectory) == len(seq) - 4 and got.trajectory.timestamps[0] == seq.timestamps[4]
    assert np.array_equal(got.trajectory.poses[0], np.eye(4)) and got.motions.shape == (len(seq) - 5, 6)
    s = score(got, seq.ground_truth, 0.01)[0]
    assert s["ate_sim3_m"] > 0 and s["rpe_rot_deg"] > 0
    summary = bs.summarise("x", {("a", 0): s, ("a", 4): dict(s, ate_sim3_m=2 * s["ate_sim3_m"])},
                           {("a", 0): s, ("a", 4): s}, 1.0)
    assert summary.per_clip["a"]["spread"] == pytest.approx(2.0)
    assert summary.per_clip["a"]["ate"] == pytest.approx(np.sqrt(2) * s["ate_sim3_m"])
    assert summary.log_ratio == pytest.approx(np.log(2) / 2)


def test_the_target_is_the_classical_gt_scale_figure_at_each_start(recorded):
    seq, spec, _ = recorded
    motions = run_baseline(seq, spec.input_size).motions
    whole = score(run_baseline(seq, spec.input_size), seq.ground_truth, 0.01)[0]["ate_gt_scale_m"]
    assert bs.reference_ate(motions, seq.timestamps, seq.ground_truth, 0, 0.01) == pytest.approx(whole, abs=1e-12)
    later = dataclasses.replace(seq, frames=seq.frames[4:], timestamps=seq.timestamps[4:])
    started = score(run_baseline(later, spec.input_size), seq.ground_truth, 0.01)[0]["ate_gt_scale_m"]
    assert bs.reference_ate(motions, seq.timestamps, seq.ground_truth, 4, 0.01) == pytest.approx(started, abs=1e-9)
    assert started != pytest.approx(whole, rel=1e-3)  # a later start is another figure


def test_the_ratio_to_the_target():
    runs = {("a", 0): {"ate_sim3_m": 0.2, "rpe_rot_deg": 0.1}, ("a", 3): {"ate_sim3_m": 0.1, "rpe_rot_deg": 0.1}}
    target = {("a", 0): {"ate_gt_scale_m": 0.1}, ("a", 3): {"ate_gt_scale_m": 0.4}}
    summary = bs.summarise("x", runs, None, 1.0, target)
    assert summary.vs_reference == pytest.approx((np.log(2) + np.log(0.25)) / 2)
    assert summary.log_ratio is None and bs.summarise("x", runs, None, 1.0).vs_reference is None
    assert "to the target -0.347" in bs.line(summary)
    assert bs.reference_line(target).endswith("a: 0.200")


def test_a_missing_clip_folder_is_one_line(tmp_path):
    result = CliRunner().invoke(bs.app, ["", "--clip", str(tmp_path / "nowhere"), "--skip-shared",
                                         "--synthetic-sequences", "0"])
    assert result.exit_code == 2
    assert result.output.strip().count("\n") == 0 and "nowhere" in result.output


@pytest.mark.skipif(not (SHARED_DATA / "kitti_seq1").is_dir(), reason="../shared/data/kitti_seq1 is not here")
def test_the_command_on_a_real_clip(tmp_path):
    out = tmp_path / "record.json"
    result = CliRunner().invoke(bs.app, ["", "window=4", "--clip", str(SHARED_DATA / "kitti_seq1"), "--skip-shared",
                                         "--synthetic-sequences", "0", "--max-frames", "16", "--offsets", "0,2",
                                         "--json", str(out)])
    assert result.exit_code == 0, result.output
    record = json.loads(out.read_text())
    assert [s["spec"] for s in record["summaries"]] == ["", "window=4"]
    assert set(record["runs"][""]) == {"kitti_seq1@0", "kitti_seq1@2"}
    assert all(r["ate_sim3_m"] > 0 for r in record["runs"]["window=4"].values())
    assert record["summaries"][0]["log_ratio"] is None and record["summaries"][1]["log_ratio"] is not None
    assert record["machine"]["cpus"] and record["offsets"] == [0, 2]
    assert set(record["reference"]) == {"kitti_seq1@0", "kitti_seq1@2"}
    assert all(r["ate_gt_scale_m"] > 0 for r in record["reference"].values())
    assert all(s["vs_reference"] is not None for s in record["summaries"]) and "target" in result.output


def test_the_interval_resamples_clips_not_starts():
    # two clips, each start of a clip the same: a draw is aa (0.1), bb (0.3) or ab / ba (0.2), each pair 1/4
    ratios = {("a", 0): 0.1, ("a", 3): 0.1, ("b", 0): 0.3, ("b", 3): 0.3}
    assert bs.clip_interval(ratios) == pytest.approx((0.1, 0.3))
    assert bs.clip_interval(ratios) == bs.clip_interval(ratios)  # seeded
    # a draw pools the drawn clips' runs as the mean does: a (one start at 0) with b (three at 0.4) is 0.3
    pooled = {("a", 0): 0.0, ("b", 0): 0.4, ("b", 3): 0.4, ("b", 6): 0.4}
    low, high = bs.clip_interval(pooled)
    assert (low, high) == pytest.approx((0.0, 0.4))
    assert bs.clip_interval({("a", 0): 0.1, ("a", 3): -0.5}) is None  # one clip: no spread to measure
    assert bs.clips_better({("a", 0): -0.2, ("a", 3): 0.1, ("b", 0): 0.3, ("c", 0): 0.0}) == (1, 1)


def test_the_summary_line_gives_the_interval():
    base = {("a", 0): {"ate_sim3_m": 0.1, "rpe_rot_deg": 0.1}, ("b", 0): {"ate_sim3_m": 0.2, "rpe_rot_deg": 0.1}}
    runs = {("a", 0): {"ate_sim3_m": 0.1 * np.e ** 0.1, "rpe_rot_deg": 0.1},
            ("b", 0): {"ate_sim3_m": 0.2 * np.e ** -0.3, "rpe_rot_deg": 0.1}}
    summary = bs.summarise("x", runs, base, 1.0)
    assert summary.log_ratio == pytest.approx(-0.1)
    assert summary.interval == pytest.approx((-0.3, 0.1)) and summary.clips_better == (1, 1)
    assert json.loads(json.dumps(dataclasses.asdict(summary)))["clips_better"] == [1, 1]  # the record takes it
    assert "log ATE ratio -0.100 (95 % -0.300 to +0.100 over clips; 1 clips lower, 1 higher)" in bs.line(summary)
    first = bs.summarise("", base, None, 1.0)
    assert first.interval is None and first.clips_better is None and "95 %" not in bs.line(first)


def test_a_replay_on_the_finer_view_is_the_runtime_back_end_on_it():
    """Records made for ``view=2`` carry the 480x640 source's own pixels; replayed at ``view=2`` they give
    the stream's poses exactly, and a default spec beside it ignores the view (the records' network input is
    the same)."""
    seq = render_synthetic(0, 14, (480, 640))
    spec = load_model_dir(None)
    view = bs.recording_view([BackendConfig(), BackendConfig(view=2.0)])
    records = bs.record_sequence(seq, spec, threads=2, view=view)
    assert records[3].view.grey.shape == (480, 640)
    vo = Odometry(spec, intrinsics=seq.intrinsics, threads=2, scale=ScaleMode.NETWORK,
                  backend=make_stage(Backend.BA, view=2.0))
    expected, _, _ = track_all(vo, seq)
    assert np.array_equal(bs.replay(records, BackendConfig(view=2.0)).trajectory.poses, expected.poses)
    plain, _, _ = track_all(Odometry(spec, intrinsics=seq.intrinsics, threads=2, scale=ScaleMode.NETWORK), seq)
    assert np.array_equal(bs.replay(records, BackendConfig()).trajectory.poses, plain.poses)


def test_one_finer_view_per_run():
    assert bs.recording_view([BackendConfig(), BackendConfig(window=8)]) == 1.0
    assert bs.recording_view([BackendConfig(view=2.0), BackendConfig(view=2.0, window=8)]) == 2.0
    with pytest.raises(ValueError, match=r"view: one finer tracking view per run \(the records carry one\), "
                                         r"got \[1.5, 2.0\]"):
        bs.recording_view([BackendConfig(view=1.5), BackendConfig(view=2.0)])
