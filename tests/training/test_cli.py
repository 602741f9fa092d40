"""mvo-train: one-line errors (exit 2) before any training, a dry run, a budget stop and a resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mvoformer.cli.train import app
from tests.support.toy_dataset import write_toy_dataset

RECIPE = """
name = "cli"
epochs = 2
batch_size = 4
input_size = [32, 48]
[model]
preset = "tiny_flow_only"
[[data.datasets]]
path = "{root}"
[schedule]
warmup_epochs = 0
[run]
threads = 1
device = "cpu"
"""


@pytest.fixture
def recipe(tmp_path):
    root = write_toy_dataset(tmp_path / "toy", sequences=2, frames=6)
    path = tmp_path / "recipe.toml"
    path.write_text(RECIPE.format(root=root))
    return path, root


@pytest.fixture
def fails(runner):
    """``fails(args, *words)``: mvo-train on ``args`` exits 2 with one ``error:`` line holding every word."""

    def check(args, *words):
        result = runner.invoke(app, [str(a) for a in args])
        err = result.stderr.strip()
        assert result.exit_code == 2, (result.exit_code, result.output, err)
        assert err.startswith("error: ") and "\n" not in err and all(w in err for w in words), err
        return err

    return check


def test_bad_recipes(recipe, tmp_path, fails):
    path, root = recipe
    fails([], "give --config")
    fails(["--config", tmp_path / "nope.toml"], "no such config file", "default_model")
    bad = tmp_path / "bad.toml"
    bad.write_text(path.read_text() + "[optimizer]\nlr = 'fast'\n")
    fails(["--config", bad], "optimizer.lr must be a finite number")
    bad.write_text(path.read_text() + "[optimizer]\nmomentum = 0.9\n")
    fails(["--config", bad], "unknown key 'optimizer.momentum'")
    fails(["--config", path, "--set", "epochs"], "--set takes KEY=VALUE")
    fails(["--config", path, "--set", "batch_size=many"], "batch_size must be an integer")
    fails(["--config", path, "--precision", "fp8"], "Invalid value for '--precision': 'fp8' is not one of 'auto', "
          "'fp32', 'bf16', 'fp16'. (mvo-train -h lists the options)")
    fails(["--config", path, "--set", "run.precision='fp8'"], "run.precision must be one of")
    fails(["--config", path, "--threads", "100000"], "run.threads 100000 is far beyond this machine's")


def test_bad_datasets_fail_before_training(recipe, tmp_path, fails):
    path, root = recipe
    out = tmp_path / "out"
    fails(["--config", path, "--data", tmp_path / "missing", "--out", out], "no such folder", "missing")
    (root / "train_pose" / "0001_toy.txt").unlink()
    fails(["--config", path, "--out", out], "2 sequence folders", "1 pose files")
    rows = np.loadtxt(root / "train_pose" / "0000_toy.txt")
    rows[2, 0] = np.inf
    np.savetxt(root / "train_pose" / "0001_toy.txt", rows)
    fails(["--config", path, "--out", out], "0001_toy.txt", "pose row 3 is not finite")
    np.savetxt(root / "train_pose" / "0001_toy.txt", np.ones((5, 7)))
    fails(["--config", path, "--out", out], "5 poses for 6 frames")
    assert not out.exists()  # nothing was written: every check comes first


def test_dry_run_budget_stop_and_resume(recipe, tmp_path, runner, fails):
    path, _ = recipe
    out = tmp_path / "run"
    result = runner.invoke(app, ["--config", str(path), "--dry-run"])
    assert result.exit_code == 0 and "2 sequences, 10 pairs, 10 samples per epoch, 2 batches of 4" in result.stdout
    err = fails(["--config", path, "--dry-run", "--batch-size", "11"], "10 samples per epoch, fewer than batch_size 11")
    assert "last partial batch is dropped" in err  # the run's own check, before anything says "all checked"
    result = runner.invoke(app, ["--config", str(path), "--dry-run", "--batch-size", "11"])
    assert "all checked" not in result.stdout
    result = runner.invoke(app, ["--config", str(path), "--out", str(out), "--max-minutes", "1e-9"])
    assert result.exit_code == 0, result.output
    assert "mvo-train --resume" in result.stdout and (out / "last.pt").is_file() and not (out / "final.pt").exists()
    result = runner.invoke(app, ["--resume", str(out / "last.pt"), "--max-minutes", "0"])
    assert result.exit_code == 0, result.output
    steps = [json.loads(line)["step"] for line in (out / "log.jsonl").read_text().splitlines()]
    assert steps == [1, 2, 3, 4] and (out / "final.pt").is_file()
    fails(["--config", path, "--out", out], "already holds a training run")
    fails(["--resume", out / "last.pt", "--seed", "9"], "differs from the checkpoint's in seed")
