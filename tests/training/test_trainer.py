"""The loop: it learns, repeats bit for bit, resumes bit for bit, stops on a budget, writes readable checkpoints."""

from __future__ import annotations

import dataclasses
import json

import pytest
import torch

from mvoformer.models.checkpoint_format import config_from_checkpoint
from mvoformer.models.mvoformer import MVOFormerConfig, PoseNetwork
from mvoformer.models.training import read_training_checkpoint, train
from mvoformer.models.training.config import (AugmentConfig, DataConfig, DatasetSpec, OptimizerConfig, Precision,
                                              RunConfig, ScheduleConfig, TorchDevice, TrainConfig)
from mvoformer.models.training.reproducibility import torch_globals_kept
from mvoformer.models.training.weights import SEMANTIC_ONLY, load_initial_state

from tests.support.toy_dataset import write_toy_dataset

QUIET = dict(log=lambda _: None)


def tiny(root, **kw) -> TrainConfig:
    # One thread: tiny graphs gain nothing from more, and lose a lot when other processes share the cores.
    run = RunConfig(device=TorchDevice.CPU, precision=Precision.FP32, log_every=1000, threads=1, **kw.pop("run", {}))
    base = TrainConfig(name="tiny", model=MVOFormerConfig.tiny(semantic=False), input_size=(32, 48), epochs=2,
                       batch_size=4, seed=5, data=DataConfig(datasets=(DatasetSpec(path=str(root)),)),
                       schedule=ScheduleConfig(warmup_epochs=0), optimizer=OptimizerConfig(lr=1e-3), run=run)
    return dataclasses.replace(base, **kw)


def losses(path) -> list[float]:
    return [json.loads(line)["loss"] for line in path.read_text().splitlines()]


def weights(path) -> dict:
    return read_training_checkpoint(path)[1]


def same_weights(a, b) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_loss_decreases_on_a_tiny_overfit_set(tmp_path):
    root = write_toy_dataset(tmp_path / "one", sequences=1, frames=5)  # 4 pairs: one batch
    model = dataclasses.replace(MVOFormerConfig.tiny(semantic=False), freeze_stem=False)  # no pretrained stem
    cfg = tiny(root, epochs=30, model=model, augment=AugmentConfig(enabled=False), optimizer=OptimizerConfig(lr=5e-3),
               schedule=ScheduleConfig(warmup_epochs=0, min_lr=5e-3), run={"save_every": 100})
    result = train(cfg, tmp_path / "out", **QUIET)
    curve = [r["loss"] for r in result.records]
    assert result.finished and len(curve) == 30
    assert sum(curve[-3:]) < 0.6 * sum(curve[:3]), curve


def test_same_seed_same_losses_and_weights(toy, tmp_path):
    cfg = tiny(toy, epochs=1)  # 10 samples, batches of 4: 2 steps, augmentation and dropout on
    a, b = train(cfg, tmp_path / "a", **QUIET), train(cfg, tmp_path / "b", **QUIET)
    assert [r["loss"] for r in a.records] == [r["loss"] for r in b.records] and len(a.records) == 2
    assert same_weights(weights(a.checkpoint), weights(b.checkpoint))
    c = train(dataclasses.replace(cfg, seed=6), tmp_path / "c", **QUIET)
    assert [r["loss"] for r in c.records] != [r["loss"] for r in a.records]


def test_resume_is_bit_identical(toy, tmp_path):
    cfg = tiny(toy)  # 2 epochs x 2 steps
    straight = train(cfg, tmp_path / "straight", **QUIET)
    # Mid-epoch: a budget stops the run after its first step; the resume runs the other three.
    stopped = train(dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, max_minutes=1e-9)), tmp_path / "cut",
                    **QUIET)
    assert (stopped.steps, stopped.finished, stopped.checkpoint.name) == (1, False, "last.pt")
    resumed = train(cfg, tmp_path / "cut", resume=stopped.checkpoint, **QUIET)
    assert resumed.finished and len(resumed.records) == 3
    assert losses(tmp_path / "cut" / "log.jsonl") == losses(tmp_path / "straight" / "log.jsonl")
    assert same_weights(weights(resumed.checkpoint), weights(straight.checkpoint))
    # At an epoch boundary, extending a 1-epoch run to 2 (warm-up 0: epoch 0's lr does not depend on the total).
    first = train(dataclasses.replace(cfg, epochs=1), tmp_path / "ext", **QUIET)
    second = train(cfg, tmp_path / "ext", resume=first.checkpoint, **QUIET)
    assert losses(tmp_path / "ext" / "log.jsonl") == losses(tmp_path / "straight" / "log.jsonl")
    assert same_weights(weights(second.checkpoint), weights(straight.checkpoint))


def test_checkpoint_contents_and_readers(toy, tmp_path):
    cfg = tiny(toy, epochs=1, run={"save_every": 1})
    result = train(cfg, tmp_path / "out", **QUIET)
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["checkpoint_epoch_1.pt", "final.pt", "last.pt", "log.jsonl", "train_config.json"]
    config, state, meta = read_training_checkpoint(result.checkpoint)
    assert config == cfg.model
    PoseNetwork(config).load_state_dict(state, strict=True)
    assert meta["format"] == "mvoformer-train" and meta["epoch"] == 1 and meta["step"] == 2
    assert meta["flow_source"] == "sea_raft" and meta["input_size"] == [32, 48] and "optimizer_state" not in meta
    raw = torch.load(result.checkpoint, weights_only=True)
    assert config_from_checkpoint(raw) == cfg.model  # what the exporter reads
    assert set(raw) >= {"model_state", "config", "train_config", "optimizer_state", "scheduler_state", "epoch", "rng"}


def test_init_from_a_flow_only_model_into_the_full_model(toy, tmp_path):
    flow_only = train(tiny(toy, epochs=1), tmp_path / "s1", **QUIET)
    _, state, _ = read_training_checkpoint(flow_only.checkpoint)
    full = PoseNetwork(MVOFormerConfig.tiny(semantic=True))
    before = {k: v.clone() for k, v in full.state_dict().items()}
    kept = load_initial_state(full, state, "s1")
    semantic_keys = set(full.state_dict()) - set(PoseNetwork(MVOFormerConfig.tiny(semantic=False)).state_dict())
    assert set(kept) == semantic_keys and all(SEMANTIC_ONLY.match(k) for k in semantic_keys)
    after = full.state_dict()
    assert all(torch.equal(after[k], state[k]) for k in state)
    assert all(torch.equal(after[k], before[k]) for k in kept)
    wider = PoseNetwork(dataclasses.replace(MVOFormerConfig.tiny(semantic=False), head_dims=(8, 8)))
    with pytest.raises(ValueError, match=r"mis-shaped \d+: .*head.heads.0.translation.0.bias \(16,\) != \(8,\)"):
        load_initial_state(wider, state, "s1")


def test_full_model_trains_with_a_frozen_semantic_branch(toy, tmp_path):
    from mvoformer.models.dinov3 import DINOv3Config, DINOv3ViT, SemanticTokens

    vit = DINOv3ViT(DINOv3Config(name="test", embed_dim=16, depth=1, num_heads=1, n_storage_tokens=1))
    vit.init_weights()
    frozen = {k: v.clone() for k, v in vit.state_dict().items()}
    cfg = tiny(toy, epochs=1, model=MVOFormerConfig.tiny(semantic=True))
    result = train(cfg, tmp_path / "full", semantic=SemanticTokens(vit), **QUIET)
    # The flow-only loss has exactly 0 here; the uncertainty term can have either sign (0.8 mean log U).
    assert all(r["loss_uncertainty"] != 0 and torch.isfinite(torch.tensor(r["loss"])) for r in result.records)
    _, state, meta = read_training_checkpoint(result.checkpoint)
    assert any(k.startswith("decoder.motion_semantic.") for k in state)
    assert all(torch.equal(meta["dinov3_state"][k], frozen[k]) for k in frozen)  # DINOv3 stays frozen
    assert meta["dinov3_config"]["embed_dim"] == 16


def test_errors_before_training(toy, tmp_path):
    with pytest.raises(ValueError, match="fewer than batch_size 64"):
        train(tiny(toy, batch_size=64), tmp_path / "big", **QUIET)
    with pytest.raises(ValueError, match="needs the DINOv3"):
        train(tiny(toy, model=MVOFormerConfig.tiny(semantic=True)), tmp_path / "nodino", **QUIET)
    cfg = tiny(toy, epochs=1)
    done = train(cfg, tmp_path / "run", **QUIET)
    with pytest.raises(ValueError, match="already holds a training run"):
        train(cfg, tmp_path / "run", **QUIET)
    other = dataclasses.replace(cfg, optimizer=OptimizerConfig(lr=5e-4))
    with pytest.raises(ValueError, match="differs from the checkpoint's in optimizer.lr"):
        train(other, tmp_path / "run", resume=done.checkpoint, **QUIET)
    write_toy_dataset(toy, sequences=3, frames=6)  # a third sequence: another dataset
    with pytest.raises(ValueError, match="dataset differs"):
        train(cfg, tmp_path / "run", resume=done.checkpoint, **QUIET)


def test_a_run_in_process_leaves_torch_globals_as_they_were(toy, tmp_path):
    threads, deterministic = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    with torch_globals_kept():
        cfg = tiny(toy, epochs=1)
        run = dataclasses.replace(cfg.run, threads=threads + 1, deterministic=not deterministic)
        train(dataclasses.replace(cfg, run=run), tmp_path / "run", **QUIET)
        assert (torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()) == (threads + 1,
                                                                                          not deterministic)
    assert (torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()) == (threads, deterministic)
