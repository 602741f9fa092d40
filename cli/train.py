"""mvo-train: train or fine-tune MVOFormer from a TOML / JSON recipe; resumable, with a time budget.

Examples:
  mvo-train --config default_model --data synthetic/ --out runs/default   # a bundled recipe
  mvo-train --config stage1.toml --set optimizer.lr=1e-4 --epochs 20
  mvo-train --resume runs/default/last.pt --max-minutes 30          # continue where it stopped
  mvo-train --config stage2.toml --set init_from=runs/stage1/final.pt --set dinov3_weights=vits16plus.pth
  mvo-train --config stage1.toml --dry-run                          # check the config and every sequence
"""

from __future__ import annotations

import os
from enum import Enum
from pathlib import Path
from typing import List, Optional

import typer

from mvoformer.cli.common import VERSION_OPTION, Command, command_app, run_app, torch_extra
from mvoformer.runtime.errors import one_line_errors

app = command_app("Train or fine-tune MVOFormer (torch) from a recipe file.")

# CLI option -> dotted config key.
FLAG_KEYS = {"epochs": "epochs", "batch_size": "batch_size", "seed": "seed", "max_minutes": "run.max_minutes",
             "threads": "run.threads", "workers": "data.workers", "device": "run.device",
             "precision": "run.precision"}


class TrainDevice(str, Enum):
    """Mirrors mvoformer.models.training.config.TorchDevice, which cannot be imported here without torch."""

    AUTO = "auto"
    CPU = "cpu"
    CUDA = "cuda"


class TrainPrecision(str, Enum):
    """Mirrors mvoformer.models.training.config.Precision (same reason)."""

    AUTO = "auto"
    FP32 = "fp32"
    BF16 = "bf16"
    FP16 = "fp16"


@app.command(cls=Command, name="mvo-train")
@one_line_errors
def train_command(
    config: Optional[Path] = typer.Option(None, "--config", "-c", help="Training recipe: a .toml / .json file or a "
                                          "bundled one (default_model, mvoformer_stage1, mvoformer_stage2)."),
    resume: Optional[Path] = typer.Option(None, "--resume", help="Continue from this checkpoint (e.g. OUT/last.pt); "
                                          "without --config its own recipe is used."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output folder (default: runs/<name>, or the "
                                       "resumed checkpoint's folder)."),
    data: Optional[List[Path]] = typer.Option(None, "--data", help="Dataset root(s) in the official layout, replacing "
                                              "the recipe's data.datasets (intrinsics from each sequence's "
                                              "intrinsics.txt). Repeatable."),
    epochs: Optional[int] = typer.Option(None, "--epochs", help="Override epochs."),
    batch_size: Optional[int] = typer.Option(None, "--batch-size", help="Override batch_size."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Override seed."),
    max_minutes: Optional[float] = typer.Option(None, "--max-minutes", help="Stop at the first step boundary that "
                                                "would pass this wall-clock budget, with a checkpoint (a resumed "
                                                "run keeps its recipe's budget unless given)."),
    threads: Optional[int] = typer.Option(None, "--threads", help="torch threads (0: torch's default)."),
    workers: Optional[int] = typer.Option(None, "--workers", help="DataLoader worker processes."),
    device: Optional[TrainDevice] = typer.Option(None, "--device", help="torch device (auto: cuda if present)."),
    precision: Optional[TrainPrecision] = typer.Option(None, "--precision", help="auto: bf16 autocast where the "
                                                       "device has it, else fp32; fp16 is CUDA only."),
    overrides: Optional[List[str]] = typer.Option(None, "--set", help="KEY=VALUE with a dotted key and a TOML value "
                                                  "(optimizer.lr=1e-4, input_size=[240,320]). Repeatable."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Check the recipe and every sequence, then exit."),
    version: bool = VERSION_OPTION,
) -> None:
    """Train until the last epoch or the time budget; checkpoints and log.jsonl go to the output folder."""
    # Before torch loads OpenMP: idle threads sleep instead of spinning. On a CPU shared with other work a
    # spinning 2-thread torch ran 4-25x slower per step than a sleeping one (measured on 2 cores); set
    # OMP_WAIT_POLICY=ACTIVE to get the spinning back on a machine of your own.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    with torch_extra("mvo-train"):
        from mvoformer.models.training.config import (apply_overrides, parse_value, read_config_file,
                                                      train_config_from_dict)

    if config is None and resume is None:
        raise ValueError("give --config RECIPE (or --resume CHECKPOINT to continue a run)")
    if config is not None:
        raw, source = read_config_file(config), str(config)
    else:
        from mvoformer.models.training.checkpoint import load_checkpoint

        raw, source = load_checkpoint(resume)["train_config"], f"{resume}: train_config"
    settings = {}
    for item in overrides or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set takes KEY=VALUE (e.g. optimizer.lr=1e-4), got '{item}'")
        settings[key.strip()] = parse_value(value.strip())
    flags = dict(epochs=epochs, batch_size=batch_size, seed=seed, max_minutes=max_minutes, threads=threads,
                 workers=workers, device=device and device.value, precision=precision and precision.value)
    settings.update({FLAG_KEYS[k]: v for k, v in flags.items() if v is not None})
    if data:
        settings["data.datasets"] = [{"path": str(p)} for p in data]
    cfg = train_config_from_dict(apply_overrides(raw, settings), source)
    if dry_run:
        return _dry_run(cfg)

    from mvoformer.models.training.trainer import train

    out_dir = out if out is not None else (resume.parent if resume is not None else Path("runs") / cfg.name)
    result = train(cfg, out_dir, resume, log=lambda line: typer.echo(line))
    if not result.finished:
        typer.echo(f"stopped after epoch {result.epochs_done} / step {result.steps}: mvo-train --resume "
                   f"{result.checkpoint}")


def _dry_run(cfg) -> None:
    from mvoformer.models.training.layout import check_data

    index = check_data(cfg)  # the checks a run makes before training
    samples = len(index.items())
    typer.echo(f"{cfg.name}: {'full' if cfg.semantic else 'flow-only'} model, input "
               f"{cfg.input_size[0]}x{cfg.input_size[1]}, flow {cfg.data.flow.value}")
    typer.echo(f"{len(index.sequences)} sequences, {index.pairs} pairs, {samples} samples per epoch, "
               f"{samples // cfg.batch_size} batches of {cfg.batch_size}, {cfg.epochs} epochs: all checked")


def main() -> None:
    run_app(app)


if __name__ == "__main__":
    main()
