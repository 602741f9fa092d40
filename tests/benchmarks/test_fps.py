"""benchmarks/fps.py: a smoke run on tiny random models (no timed assertions), the record's fields, the
equality of the two sides' motions, and the torch side's stage timing leaving the numbers unchanged.

The smoke run exports a tiny full model and runs both sides with their memory probes: minutes on a
2-core CPU, so the tests that read it are marked slow."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from mvoformer.export.registry import PIPELINE_MOTION_TOLERANCE
from mvoformer.models.pipeline import TorchPipeline
from mvoformer.models.sea_raft import raft as raft_module

from benchmarks import _fps_frames as fps_frames
from benchmarks import _fps_models as fps_models
from benchmarks import _fps_ort as fps_ort
from benchmarks import _fps_report as report
from benchmarks import _fps_torch as fps_torch
from benchmarks import fps

PAIRS, WARMUP = 2, 1


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """One tiny run: export into a fresh cache, both sides, probes, profile."""
    tmp = tmp_path_factory.mktemp("fps")
    out = tmp / "fps.json"
    for stale in ("0.0.1-aaaa-bbbb-tiny-S-s0", "0.0.1-aaaa-bbbb-full-S-s0"):  # an earlier code's exports
        (tmp / "cache" / stale / "model").mkdir(parents=True)
    result = CliRunner().invoke(fps.app, ["--tiny", "--pairs", str(PAIRS), "--warmup", str(WARMUP), "--block", "1",
                                          "--frames", "synthetic", "--json", str(out), "--cache-dir", str(tmp / "cache"),
                                          "--no-backend-cost"])
    assert result.exit_code == 0, result.output + repr(result.exception)
    return tmp, out, result.output


@pytest.mark.slow
def test_a_new_export_replaces_the_stale_one_of_the_same_model(smoke):
    entries = sorted(p.name for p in (smoke[0] / "cache").iterdir())
    assert "0.0.1-aaaa-bbbb-tiny-S-s0" not in entries and "0.0.1-aaaa-bbbb-full-S-s0" in entries
    assert len([e for e in entries if e.endswith("-tiny-S-s0")]) == 1


@pytest.mark.slow
def test_record_is_written_with_its_provenance(smoke):
    tmp, out, output = smoke
    record = json.loads(out.read_text())
    for key in ("date", "commit", "source_digest", "threads", "providers", "notes", "wall_seconds", "markdown"):
        assert key in record, key
    assert record["threads"] == 2 and record["providers"] == ["CPUExecutionProvider"]
    machine = record["machine"]
    assert {"cpu_model", "gpu_model", "cpus", "load_average"} <= set(machine)
    assert set(machine["load_average"]) == {"start", "timed", "end_of_timing"}
    assert record["versions"]["onnxruntime"] and record["versions"]["torch"] == torch.__version__
    assert record["model"]["random_weights"] and record["model"]["input_size"] == [128, 160]
    model_dir = Path(record["model"]["dir"])
    graphs = record["model"]["graphs"]
    assert set(graphs) == {"flow_features", "flow", "dino", "decoder"}
    for entry in graphs.values():
        assert entry["sha256"] == hashlib.sha256((model_dir / entry["file"]).read_bytes()).hexdigest()
    assert record["frames"]["count"] == PAIRS + WARMUP + 1
    assert any("shared machine" in n for n in record["notes"])
    assert record["markdown"] in output  # the table is printed as well


@pytest.mark.slow
def test_both_sides_are_timed_and_compared_equal(smoke):
    record = json.loads(smoke[1].read_text())
    ort, tch = record["ort"], record["torch"]
    assert len(ort["per_pair_ms"]) == len(tch["per_pair_ms"]) == PAIRS
    # "backend" is the pass-through stage of --backend none there: timed, so its (tiny) cost is visible too
    assert {"preprocess", "flow_features", "flow", "dino", "decoder", "backend", "overhead"} == set(ort["stages"])
    assert {"sea_raft", "sea_raft.fnet", "sea_raft.cnet", "sea_raft.corr", "sea_raft.updates", "sea_raft.upsample",
            "dino", "decoder", "decoder.encoder"} <= set(tch["stages"])
    for side in (ort, tch):
        s = side["end_to_end"]
        assert s["n"] == PAIRS and s["min_ms"] <= s["median_ms"] <= s["p90_ms"] <= s["max_ms"]
    assert record["design"]["order"] == [["ort", "torch"], ["torch", "ort"]]  # ABBA over blocks of 1 pair
    parity = record["comparison"]["parity"]
    assert parity["pairs"] == PAIRS + WARMUP and parity["tolerance"] == PIPELINE_MOTION_TOLERANCE
    assert parity["equal"] and parity["rel"] <= PIPELINE_MOTION_TOLERANCE
    assert parity["scale"] > 0  # motions that are not all zero, so equality means something


@pytest.mark.slow
def test_memory_parameters_and_profile(smoke):
    record = json.loads(smoke[1].read_text())
    probes = record["memory"]["probes"]
    assert probes["ort"]["torch_imported"] is False  # the runtime side alone never loads torch
    for side in ("ort", "torch"):
        assert probes[side]["peak_rss_mb"] >= probes[side]["peak_rss_mb_after_load"] > 0
    assert record["memory"]["main_process_peak_mb"] > 0
    params = record["parameters"]
    assert params["torch"]["total"] == sum(params["torch"][k] for k in ("mvoformer_decoder", "sea_raft", "dinov3"))
    assert set(params["onnx_initializers"]) == {"flow_features", "flow", "dino", "decoder"}
    for graph, p in record["profile"].items():
        shares = [o["share"] for o in p["ops"]]
        assert p["runs"] >= 3 and p["kernels_ms"] > 0 and p["top_nodes"], graph
        assert shares == sorted(shares, reverse=True) and 0 < sum(shares) <= 1 + 1e-9, graph


@pytest.mark.slow
def test_a_model_dir_without_checkpoints_skips_torch_with_a_note(smoke, tmp_path):
    tmp, out, _ = smoke
    model_dir = json.loads(out.read_text())["model"]["dir"]
    second = tmp_path / "ort_only.json"
    result = CliRunner().invoke(fps.app, ["--model", model_dir, "--pairs", "1", "--warmup", "0", "--frames",
                                          "synthetic", "--no-probes", "--no-profile", "--no-backend-cost", "--json",
                                          str(second)])
    assert result.exit_code == 0, result.output + repr(result.exception)
    record = json.loads(second.read_text())
    assert record["torch"] is None and record["comparison"] is None
    assert any("torch side skipped" in n for n in record["notes"])
    assert not record["model"]["random_weights"]


@pytest.mark.slow
def test_stage_timing_leaves_the_official_numbers_unchanged(smoke):
    """The hooked, piecewise-timed official-style step gives TorchPipeline(official_style=True)'s motions;
    the timing is the side's own copy's ``stage_timer``: the loaded model and Sea-RAFT's module are untouched."""
    record = json.loads(smoke[1].read_text())
    sources = fps_models.Sources(**{k: (Path(v) if v and k != "sea_raft_variant" else v)
                                    for k, v in record["model"]["torch_sources"].items()})
    models = fps_models.load_torch_models(sources)
    clip = fps_frames.load_clip("synthetic", 3, (128, 160))
    side = fps_torch.OfficialTorch(models, clip, (128, 160), threads=2)
    original_lookup = raft_module.lookup
    got = [side.step(f).motion for f in clip.frames][1:]
    assert raft_module.lookup is original_lookup and models.sea_raft.stage_timer is None
    assert side.sea_raft.stage_timer is not None and side.clock.take() == {}  # every stage was taken per step
    images = [torch.from_numpy(side.preprocess(f, clip.bgr)) for f in clip.frames]
    expected = TorchPipeline(models.decoder, models.sea_raft, models.dino, official_style=True).motions(
        images, side.layer)
    np.testing.assert_allclose(np.stack(got), expected.double().numpy(), rtol=0, atol=1e-6)


def test_statistics_are_the_usual_ones():
    s = report.stats([0.001 * v for v in range(1, 11)])  # 1..10 ms
    assert s["median_ms"] == pytest.approx(5.5) and s["p90_ms"] == pytest.approx(9.1)
    assert s["mean_ms"] == pytest.approx(5.5) and s["n"] == 10


def test_bad_options_fail_in_one_line(tmp_path):
    result = CliRunner().invoke(fps.app, ["--tiny", "--pairs", "0", "--json", str(tmp_path / "x.json")])
    assert result.exit_code == 2 and "--pairs" in result.output
    result = CliRunner().invoke(fps.app, ["--tiny", "--omp-wait-policy", "busy", "--json", str(tmp_path / "x.json")])
    assert result.exit_code == 2 and "--omp-wait-policy" in result.output
    assert fps_ort.peak_rss_mb() > 0


@pytest.mark.slow
def test_the_back_end_cost_is_measured_on_both_sides():
    """Two ABBA rounds of the sample clip with and without the back end (the README's cost figures)."""
    from benchmarks import _fps_backend

    result = _fps_backend.measure(rounds=2, passes=1, threads=2)
    assert result["order"] == ["none", "ba", "ba", "none"]
    ba, none = result["median"]["ba"], result["median"]["none"]
    assert 0 < none["backend_ms_per_frame"] < 0.5 < ba["backend_ms_per_frame"]  # pass-through costs nothing
    assert result["runs"]["ba"][0]["stats"]["keyframes"] > 1 and not result["runs"]["none"][0]["stats"]
    assert result["fps_with_backend"] == pytest.approx(1e3 / ba["ms_per_frame"])
    assert "| back end stage, ms per frame (mean) |" in _fps_backend.markdown(result)
    per_round = result["per_round"]
    assert per_round["added_ms_per_frame"] == pytest.approx(
        [b["ms_per_frame"] - n["ms_per_frame"] for b, n in zip(result["runs"]["ba"], result["runs"]["none"])])
    assert len(per_round["ratio"]) == 2 and f"in every round): {result['targets']['verdict']}." in \
        _fps_backend.markdown(result)  # the printed table states the verdict


@pytest.mark.slow
def test_the_back_end_cost_on_a_vga_clip_with_its_tracks_on_the_source_pixels(shared_data):
    """--stream and --view: TUM fr1/rpy's 640x480 frames, the ba side tracking on all of them."""
    from benchmarks import _fps_backend

    rgb = shared_data / "rgbd_dataset_freiburg1_rpy_150" / "rgb"
    result = _fps_backend.measure(rounds=1, passes=1, threads=2, source=rgb,
                                  intrinsics=(517.3, 516.5, 318.6, 255.3), view=2.0)
    assert result["runs"]["ba"][0]["view_size"] == [480, 640] and result["runs"]["none"][0]["view_size"] is None
    assert "640x480 -> the default model's 240x320" in result["stream"]
    assert "| --backend none | --backend ba --track-view 2 |" in _fps_backend.markdown(result)
    assert result["median"]["ba"]["backend_ms_per_frame"] > 1.0


def test_the_back_end_cost_verdict_needs_every_round():
    from benchmarks._fps_backend import TARGET_FPS, TARGET_MS, verdict

    assert verdict([TARGET_MS - 1, 3.0], [TARGET_FPS + 1, 30.0]) == "met"
    assert verdict([TARGET_MS + 1, 3.0], [TARGET_FPS + 1, 30.0]) == "inconclusive"  # one round under load
    assert verdict([3.0, 4.0], [TARGET_FPS - 1, 10.0]) == "not met"  # cheap, but the model alone is too slow
