"""mvo-export through the real CLI: tiny random checkpoints in, a model directory the runtime runs out;
bad input is one line on stderr and exit code 2; --help never imports torch."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from mvoformer.cli.export import DISPreset, SeaRAFTVariant, app
from mvoformer.export.registry import example_intrinsics, textured_frames
from mvoformer.models.dinov3 import VITS16PLUS, random_state_dict
from mvoformer.models.mvoformer import MVOFormerConfig, random_official_state
from mvoformer.models.sea_raft import SeaRAFTConfig, Variant, random_official_state_dict
from mvoformer.runtime.contract import MANIFEST_NAME, Configuration, FlowSource, Graph
from mvoformer.runtime.dis_flow import PRESETS
from mvoformer.runtime.model_dir import load_model_dir, sha256_file
from mvoformer.runtime.odometry import Odometry
from mvoformer.runtime.precision import Precision

from tests.support import readme
from tests.support.tiny_models import TINY_SIZE, tiny_model_dir, write_tiny_checkpoints

SIZE = ["--height", str(TINY_SIZE[0]), "--width", str(TINY_SIZE[1])]


@pytest.fixture
def run(runner):
    """``run(*args)``: mvo-export in-process on ``args`` (each one str()-ed)."""
    return lambda *args: runner.invoke(app, [str(a) for a in args])


def one_line_error(result, *fragments: str) -> None:
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    """Tiny full model with its DINOv3 weights in a separate file, and a tiny Sea-RAFT (for the error cases;
    the full-size test exports such a model through this CLI)."""
    return write_tiny_checkpoints(tmp_path_factory.mktemp("ck"), Configuration.FULL, FlowSource.SEA_RAFT,
                                  dino_inside=False)


def test_cli_exports_a_model_directory_that_the_runtime_runs(tmp_path, run):
    ck = write_tiny_checkpoints(tmp_path / "ck", Configuration.FLOW_ONLY, FlowSource.DIS)
    out = tmp_path / "model"
    out.mkdir()  # an empty directory is fine
    result = run("--mvoformer", ck.mvoformer, "--flow-source", "dis", "--out", out, *SIZE)
    assert result.exit_code == 0, result.output + str(result.exception)
    assert "decoder.onnx" in result.output and "motion max abs" in result.output  # verified after export
    assert sorted(p.name for p in out.iterdir()) == ["decoder.onnx", MANIFEST_NAME]
    spec = load_model_dir(out)
    assert spec.configuration is Configuration.FLOW_ONLY and spec.flow_source is FlowSource.DIS
    assert spec.dis_params == {"preset": "medium", "finest_scale": None, "variational_iterations": None}
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    assert manifest["checkpoints"]["mvoformer"] == {"file": ck.mvoformer.name, "sha256": sha256_file(ck.mvoformer)}
    # The same checkpoint through the library gives the same bytes (reproducible, no paths or times inside).
    reference = tiny_model_dir(tmp_path / "ref", Configuration.FLOW_ONLY, FlowSource.DIS)
    assert sha256_file(out / "decoder.onnx") == sha256_file(reference / "decoder.onnx")
    h, w = TINY_SIZE
    frames = textured_frames(3, h, w)
    vo = Odometry(out, intrinsics=example_intrinsics(h, w).as_tuple(), device="cpu", threads=2, bgr=False, backend="none")
    motions = [vo.track(f.permute(1, 2, 0).numpy().astype(np.uint8))[0].motion for f in frames][1:]
    assert np.isfinite(motions).all() and np.abs(motions).max() > 1e-3

    # Now the directory holds a model: refused without --force (what --force replaces: test_onnx_io).
    one_line_error(run("--mvoformer", ck.mvoformer, "--flow-source", "dis", "--out", out, *SIZE),
                   "is not empty", "--force")


@pytest.fixture(scope="module")
def sea_raft_s(tmp_path_factory):
    path = tmp_path_factory.mktemp("s") / "SEA-RAFT-S.pth"
    torch.save(random_official_state_dict(SeaRAFTConfig.for_variant("S"), seed=1), path)
    return path


def test_bad_inputs_get_one_line_and_exit_2(checkpoints, sea_raft_s, tmp_path, run):
    out = ("--out", tmp_path / "never")
    dino = tmp_path / "dinov3_vits16plus.pth"
    torch.save(random_state_dict(VITS16PLUS), dino)
    one_line_error(run("--mvoformer", dino, "--sea-raft", sea_raft_s, *out),
                   "--mvoformer", "not an MVOFormer checkpoint", "DINOv3")
    one_line_error(run("--mvoformer", checkpoints.mvoformer, "--sea-raft", sea_raft_s, "--sea-raft-variant", "M",
                       "--dinov3", checkpoints.dinov3, *out),
                   "holds variant S weights, --sea-raft-variant M was asked")
    truncated = tmp_path / "MVOFormer.pth"
    truncated.write_bytes(checkpoints.mvoformer.read_bytes()[:2000])
    one_line_error(run("--mvoformer", truncated, "--sea-raft", sea_raft_s, *out), "not a readable checkpoint")
    one_line_error(run("--mvoformer", checkpoints.mvoformer, "--sea-raft", checkpoints.sea_raft, *out),
                   "without DINOv3 weights: pass --dinov3")
    one_line_error(run("--mvoformer", tmp_path / "missing.pth", "--sea-raft", sea_raft_s, *out), "no such file")
    one_line_error(run("--mvoformer", checkpoints.mvoformer, "--out", tmp_path / "x", "--height", "484"),
                   "multiple of 8")
    assert not (tmp_path / "never").exists()


def test_cli_choices_mirror_the_library_enums():
    assert [v.value for v in SeaRAFTVariant] == [v.value for v in Variant]
    assert [p.value for p in DISPreset] == list(PRESETS)


def test_help_does_not_import_torch():
    code = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('torch', 'onnx', 'onnxscript'):
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
from mvoformer.cli.export import main
sys.argv = ['mvo-export', '--help']
main()
"""
    env = {**os.environ, "COLUMNS": "200"}  # rich shortens long option names in narrow terminals
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert "--mvoformer" in out.stdout and "--sea-raft-variant" in out.stdout


@pytest.mark.slow  # 20 s: an fp32 export, calibration and the int8 reduction; test_reduce covers the parts fast
def test_cli_exports_checkpoints_at_a_reduced_precision_in_one_go(tmp_path, run):
    from tests.support.clip import write_kitti_clip

    ck = write_tiny_checkpoints(tmp_path / "ck", Configuration.FLOW_ONLY, FlowSource.DIS)
    clip = write_kitti_clip(tmp_path / "clip", count=4)
    out = tmp_path / "model"
    result = run("--mvoformer", ck.mvoformer, "--flow-source", "dis", "--out", out, *SIZE, "--precision", "int8",
                 "--no-speed-check", "--calibration-frames", clip, "--calibration-pairs", 2, "--threads", 2)
    assert result.exit_code == 0, result.output + str(result.exception)
    assert "decoder: int8 (Conv+Gemm+MatMul), motion rel" in result.output and "end to end over 2" in result.output
    assert sorted(p.name for p in out.iterdir()) == ["decoder.onnx", MANIFEST_NAME]  # the fp32 staging is gone
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".model")]
    assert load_model_dir(out).precisions == {Graph.POSE_NETWORK: Precision.INT8}


def test_cli_reduces_an_exported_directory(tmp_path, run):
    from tests.support.clip import write_kitti_clip

    model = tiny_model_dir(tmp_path, Configuration.FLOW_ONLY, FlowSource.DIS)
    clip = write_kitti_clip(tmp_path / "clip", count=4)
    out = tmp_path / "fp16"
    result = run("--from-model", model, "--precision", "fp16", "--out", out, "--calibration-frames", clip,
                 "--calibration-pairs", 2)
    assert result.exit_code == 0, result.output + str(result.exception)
    assert "decoder: fp16, motion rel" in result.output
    assert json.loads((out / MANIFEST_NAME).read_text())["graphs"]["decoder"]["precision"]["numerics"] == "fp16"


def test_cli_precision_options_fail_in_one_line(tmp_path, run, checkpoints):
    model = tiny_model_dir(tmp_path, Configuration.FLOW_ONLY, FlowSource.DIS)
    one_line_error(run("--out", tmp_path / "a", "--precision", "int8"), "give --mvoformer", "or --from-model")
    one_line_error(run("--mvoformer", checkpoints.mvoformer, "--from-model", model, "--out", tmp_path / "b"),
                   "give --mvoformer")
    one_line_error(run("--from-model", model, "--out", tmp_path / "c"), "--from-model needs --precision int8 or fp16")
    one_line_error(run("--from-model", model, "--precision", "int8", "--out", tmp_path / "d",
                       "--calibration-frames", tmp_path / "nowhere"), "--calibration-frames", "nowhere")
    assert run("--from-model", model, "--precision", "bf16", "--out", tmp_path / "e").exit_code == 2


def stage_1_files(folder, config):
    """``stage_1_model.pth`` as the official builder saves stage 1 (the motion-semantic block, no DINOv3
    weights) and Sea-RAFT M weights, under the README's names."""
    torch.save({"model_state": random_official_state(config, seed=0)}, folder / "stage_1_model.pth")
    torch.save(random_official_state_dict(SeaRAFTConfig.for_variant("M"), seed=2),
               folder / "Tartan-C-T-TSKH-kitti432x960-M.pth")


def readme_stage_1_command():
    return next(argv for argv in readme.commands("mvo-export") if "stage_1_model.pth" in argv)


def test_the_readme_stage_1_command_reads_an_official_stage_1_file_as_flow_only(tmp_path, monkeypatch):
    from mvoformer.export.sources import load_sources

    stage_1_files(tmp_path, MVOFormerConfig.tiny())
    monkeypatch.chdir(tmp_path)
    argv = readme_stage_1_command()
    options = dict(zip(argv[1::2], argv[2::2]))
    models = load_sources(options["--mvoformer"], options["--sea-raft"], sea_raft_variant=options["--sea-raft-variant"])
    assert models.configuration is Configuration.FLOW_ONLY and models.dino is None
    assert models.sea_raft_variant == "L" and models.sea_raft.config.iterations == 12
    assert models.notes == ["--mvoformer stage_1_model.pth holds the motion-semantic block but no DINOv3 weights (as "
                            "the official stage-1 file does): exporting the flow-only configuration; pass --dinov3 "
                            "DINOV3.pth for the full model"]


@pytest.mark.slow
def test_the_readme_stage_1_command_runs_as_written(tmp_path, run, monkeypatch):
    """The whole export at the official widths and 480x640 (minutes): a model directory mvo-run loads."""
    stage_1_files(tmp_path, MVOFormerConfig.full())
    monkeypatch.chdir(tmp_path)
    argv = readme_stage_1_command()
    result = run(*argv[1:])
    assert result.exit_code == 0, result.output + str(result.exception)
    assert "exporting the flow-only configuration" in result.stderr
    spec = load_model_dir(tmp_path / "stage1_L")
    assert spec.configuration is Configuration.FLOW_ONLY and spec.manifest["sea_raft"]["iterations"] == 12
