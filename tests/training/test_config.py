"""TrainConfig: official defaults, strict TOML / JSON loading, overrides, the bundled recipes."""

from __future__ import annotations

import json

import pytest

from mvoformer.models.mvoformer import MVOFormerConfig, PoseNetwork
from mvoformer.models.training.config import (BUNDLED_RECIPES, Precision, TrainConfig, TrainConfigError, TrainingFlow,
                                              apply_overrides, bundled_recipes, load_train_config, parse_value,
                                              read_config_file, train_config_from_dict, train_config_to_dict)


def test_defaults_are_the_official_recipe():
    c = TrainConfig()
    assert (c.optimizer.lr, c.optimizer.weight_decay, c.optimizer.grad_clip, c.optimizer.betas) == (5e-5, 1e-4, 1.0,
                                                                                                   (0.9, 0.999))
    assert (c.schedule.warmup_epochs, c.schedule.warmup_init_lr, c.schedule.min_lr) == (3, 1e-5, 1e-7)
    assert (c.batch_size, c.epochs, c.seed, c.input_size) == (64, 50, 666, (480, 640))
    assert (c.augment.max_scale, c.augment.brightness, c.augment.contrast, c.augment.saturation) == (2.5, .2, .2, .1)
    assert not c.augment.keep_center and not c.augment.fix_ratio and c.run.precision is Precision.AUTO
    assert c.model == MVOFormerConfig.full() and c.run.save_every == 5


def write(tmp_path, text, name="c.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_toml_json_and_round_trip(tmp_path):
    toml = write(tmp_path, 'epochs = 3\ninput_size = [64, 96]\n[model]\npreset = "tiny_flow_only"\nhidden_dim = 64\n'
                           '[[data.datasets]]\npath = "x"\nrepeat = 2\n[data.dis]\npreset = "fast"\n')
    c = load_train_config(toml)
    assert c.model == MVOFormerConfig(**{**MVOFormerConfig.tiny(False).__dict__, "hidden_dim": 64})
    assert c.data.datasets[0].repeat == 2 and c.data.dis.preset == "fast" and c.input_size == (64, 96)
    as_json = write(tmp_path, json.dumps(train_config_to_dict(c)), "c.json")
    assert load_train_config(as_json) == c
    assert train_config_from_dict(train_config_to_dict(c)) == c


@pytest.mark.parametrize("text,words", [
    ("epochs = 'ten'\n", ["c.toml", "epochs must be an integer", "'ten'"]),
    ("epochs = 2.5\n", ["epochs must be an integer"]),
    ("[optimizer]\nlr = true\n", ["optimizer.lr must be a finite number"]),
    ("[optimizer]\nlearning_rate = 1e-4\n", ["unknown key 'optimizer.learning_rate'", "known: lr"]),
    ("bogus = 1\n", ["unknown key 'bogus'"]),
    ("[model]\npreset = 'huge'\n", ["model.preset must be one of", "huge"]),
    ("[model]\nhidden_dim = 30\n", ["model: invalid MVOFormerConfig"]),
    ("[[data.datasets]]\npath = 'x'\ntype = 'nyu'\n", ["data.datasets[0]", "type must be 'auto' or one of"]),
    ("[data]\nflow = 'raft'\n", ["data.flow must be one of stored, dis, dis_online"]),
    ("input_size = [240]\n", ["input_size must be a list of 2 values"]),
    ("[augment]\nmax_scale = 0.5\n", ["augment: max_scale must be >= 1"]),
    ("epochs = 2\n[schedule]\nwarmup_epochs = 3\n", ["warmup_epochs (3) exceeds epochs (2)"]),
    ("epochs = [\n", ["not valid TOML"]),
])
def test_bad_values_name_the_key(tmp_path, text, words):
    with pytest.raises(TrainConfigError) as info:
        load_train_config(write(tmp_path, text))
    assert "\n" not in str(info.value) and all(w in str(info.value) for w in words), str(info.value)


def test_overrides_and_values():
    assert parse_value("1e-4") == 1e-4 and parse_value("[240, 320]") == [240, 320] and parse_value("true") is True
    assert parse_value("runs/x.pt") == "runs/x.pt" and parse_value('"7"') == "7"
    data = apply_overrides({"optimizer": {"lr": 1.0}}, {"optimizer.lr": 2.0, "run.threads": 1})
    assert data == {"optimizer": {"lr": 2.0}, "run": {"threads": 1}}
    with pytest.raises(TrainConfigError, match="'optimizer' is not a table"):
        apply_overrides({"optimizer": 3}, {"optimizer.lr": 1})


def test_bundled_recipes_load_and_fit_their_budgets():
    assert bundled_recipes() == ["default_model", "mvoformer_stage1", "mvoformer_stage2"]
    assert read_config_file("default_model") == read_config_file(BUNDLED_RECIPES / "default_model.toml")
    stage1, stage2 = load_train_config("mvoformer_stage1"), load_train_config("mvoformer_stage2")
    assert stage1.model == MVOFormerConfig.flow_only() and stage1.epochs == 200 and stage1.data.flow_dir == "flow_gt"
    assert stage2.model == MVOFormerConfig.full() and stage2.epochs == 50 and stage2.init_from and stage2.dinov3_weights
    assert stage1.optimizer == stage2.optimizer == TrainConfig().optimizer
    default = load_train_config("default_model")
    assert default.data.flow is TrainingFlow.DIS and default.input_size == (240, 320) and not default.model.semantic
    network = PoseNetwork(default.model)
    values = sum(p.numel() for p in network.parameters()) + sum(b.numel() for b in network.buffers())
    assert 4 * values < 25 * 2**20 * 0.9  # fp32 decoder graph well inside the 25 MB budget
