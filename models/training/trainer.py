"""The training loop: official recipe, checkpoints that resume bit for bit, a JSONL loss log, a time budget.

``train(config, out_dir)`` runs, in order: index and check the whole dataset (any error before training),
precompute DIS flow if asked, build the network (and the frozen DINOv3 for the full model), start from
``init_from`` or ``resume``, then per epoch: set the epoch's learning rate, shuffle with the epoch's
generator, and per batch: forward under autocast, the official loss, backward, clip the global grad norm
(a non-finite norm skips the step, as the official trainer does), optimiser step, one log record.

Output folder: ``train_config.json`` (the resolved configuration), ``log.jsonl`` (one record per step:
epoch, batch, step, lr, loss and its parts, grad_norm, skipped, seconds), ``checkpoint_epoch_<e>.pt``
every ``run.save_every`` epochs, ``last.pt`` at every save and when the budget stops the run,
``final.pt`` when all epochs are done, and ``dis_cache/`` unless ``data.cache_dir`` says otherwise.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import Tensor
from torch.utils.data import DataLoader

from mvoformer.models.checkpoint_format import config_to_dict
from mvoformer.models.mvoformer import PoseNetwork, mvoformer_loss, token_similarity
from mvoformer.models.training import dis_cache
from mvoformer.models.training.checkpoint import build_payload, load_checkpoint, save_checkpoint
from mvoformer.models.training.config import TrainConfig, TrainingFlow, train_config_from_dict, train_config_to_dict
from mvoformer.models.training.dataset import PairDataset
from mvoformer.models.training.layout import DatasetIndex, check_data
from mvoformer.models.training.optim import EpochSchedule, build_optimizer
from mvoformer.models.training.reproducibility import (autocast, autocast_dtype, epoch_generator, resolve_device,
                                                       rng_state, seed_everything, set_determinism, set_rng_state)
from mvoformer.models.training.weights import load_initial_state, load_resnet_weights, read_initial_state

LOG_NAME = "log.jsonl"
# A resumed run may differ from its checkpoint in these sections / keys only: they change how, not what
# (and ``epochs``, to extend a run: the cosine schedule then follows the new total).
RESUMABLE_CHANGES = ("run", "data.workers", "data.cache_dir", "epochs")


@dataclass
class TrainResult:
    out_dir: Path
    checkpoint: Path  # the last checkpoint written
    epochs_done: int
    steps: int
    finished: bool  # all epochs done (False: stopped by the time budget)
    records: list[dict[str, Any]] = field(default_factory=list)  # this call's log records


def build_dataset(config: TrainConfig, index: DatasetIndex, out_dir: Path,
                  log: Callable[[str], None] = print) -> PairDataset:
    """The epoch's samples; fills the DIS cache first when ``data.flow = "dis"``."""
    flows = None
    if config.data.flow is TrainingFlow.DIS:
        cache_root = Path(config.data.cache_dir) if config.data.cache_dir else out_dir / "dis_cache"
        flows = dis_cache.precompute(index, config.data.dis, config.input_size, cache_root, log)
    return PairDataset(index, config.input_size, config.data.flow, config.augment, config.seed, config.data.dis, flows)


def build_semantic(config: TrainConfig, device: torch.device):
    """The frozen DINOv3 token extractor of the full model, from ``dinov3_weights``."""
    from mvoformer.models.dinov3 import SemanticTokens, load_dinov3

    backbone = load_dinov3(config.dinov3_weights)
    return SemanticTokens(backbone).to(device)


def _check_files(config: TrainConfig, semantic_given: bool, resuming: bool) -> None:
    """The weight files a run reads, checked before any data work."""
    if config.semantic and not semantic_given:
        if not config.dinov3_weights:
            raise ValueError("dinov3_weights: the full model (model.semantic = true) needs the DINOv3 ViT-S/16 or "
                             "ViT-S+/16 weights file")
        if not Path(config.dinov3_weights).is_file():
            raise ValueError(f"dinov3_weights: no such file '{config.dinov3_weights}'")
    for key in ("init_from", "resnet_weights"):
        value = getattr(config, key)
        if value and not resuming and not Path(value).is_file():
            raise ValueError(f"{key}: no such file '{value}'")


def _worker_init(_: int) -> None:
    import cv2

    torch.set_num_threads(1)  # workers share the cores with the training process
    cv2.setNumThreads(1)


class Trainer:
    """One training run; ``run()`` trains until the last epoch or the time budget."""

    def __init__(self, config: TrainConfig | None, out_dir: str | Path, resume: str | Path | None = None,
                 semantic: torch.nn.Module | None = None, log: Callable[[str], None] = print) -> None:
        self.start_time = time.perf_counter()
        self.out_dir, self.log, self.resume_path = Path(out_dir), log, resume
        resumed = load_checkpoint(resume) if resume is not None else None
        self.config = config = _resume_config(config, resumed, str(resume)) if resumed is not None else config
        if config.run.threads:
            torch.set_num_threads(config.run.threads)
        set_determinism(config.run.deterministic)
        seed_everything(config.seed)
        self.device = resolve_device(config.run)
        self.amp_dtype = autocast_dtype(config.run.precision, self.device)
        if resumed is None and ((self.out_dir / LOG_NAME).exists() or (self.out_dir / "last.pt").exists()):
            raise ValueError(f"{self.out_dir}: already holds a training run (log.jsonl / last.pt); resume it with "
                             f"--resume {self.out_dir / 'last.pt'} or choose another output folder")
        _check_files(config, semantic is not None, resumed is not None)
        self.index = check_data(config)  # every data error before anything is written
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.dataset = build_dataset(config, self.index, self.out_dir, log)
        self.batches_per_epoch = len(self.dataset) // config.batch_size
        self.model = PoseNetwork(config.model).to(self.device)  # initial weights from the seeded generator
        self.semantic = self._semantic(semantic)
        self.params = [p for p in self.model.parameters() if p.requires_grad]
        self.optimizer = build_optimizer(self.model, config.optimizer)
        self.schedule = EpochSchedule(self.optimizer, config.epochs, config.optimizer.lr, config.schedule)
        self.scaler = torch.amp.GradScaler("cuda") if self.amp_dtype is torch.float16 else None
        self.epoch = self.batch = self.step = 0
        self.epoch_loss = [0.0, 0]  # sum and count of the current epoch's losses
        self.last_loss: float | None = None
        if resumed is not None:
            self._restore(resumed)
        else:
            self._initial_weights()

    # ---- setup ---------------------------------------------------------------------------------------
    def _semantic(self, semantic: torch.nn.Module | None) -> torch.nn.Module | None:
        if not self.config.semantic:
            return None
        semantic = semantic if semantic is not None else build_semantic(self.config, self.device)
        semantic = semantic.to(self.device).requires_grad_(False)
        dim = getattr(getattr(semantic, "backbone", None), "config", None)
        if dim is not None and dim.embed_dim != self.config.model.token_dim:
            raise ValueError(f"dinov3_weights: a {dim.embed_dim}-wide DINOv3 for model.token_dim "
                             f"{self.config.model.token_dim}")
        return semantic

    def _initial_weights(self) -> None:
        """resnet_weights (ImageNet, the official stage-1 start), then init_from (it overrides them)."""
        cfg = self.config
        if cfg.resnet_weights and not cfg.init_from:
            count = load_resnet_weights(self.model, cfg.resnet_weights)
            self.log(f"resnet_weights {cfg.resnet_weights}: {count} tensors (conv1 stays new, as officially)")
        if cfg.init_from:
            state, source = read_initial_state(cfg.init_from)
            kept = load_initial_state(self.model, state, source)
            self.log(f"init_from {source}" + (f"; {len(kept)} semantic-block tensors keep their initialisation"
                                              if kept else ""))

    def _restore(self, ckpt: dict[str, Any]) -> None:
        if ckpt.get("data_fingerprint") != self.index.fingerprint():
            raise ValueError(f"{self.resume_path}: the dataset differs from the one this checkpoint trained on "
                             "(sequences, frame counts or repeats changed)")
        self.model.load_state_dict(ckpt["model_state"], strict=True)
        self.optimizer.load_state_dict(ckpt["optimizer_state"])
        self.schedule.load_state_dict(ckpt["scheduler_state"])
        if self.scaler is not None and ckpt.get("scaler_state"):
            self.scaler.load_state_dict(ckpt["scaler_state"])
        self.epoch, self.batch, self.step = int(ckpt["epoch"]), int(ckpt["batch"]), int(ckpt["step"])
        self.epoch_loss = [float(ckpt["epoch_loss"][0]), int(ckpt["epoch_loss"][1])]
        self.last_loss = ckpt.get("loss")
        set_rng_state(ckpt["rng"])
        _truncate_log(self.out_dir / LOG_NAME, self.step)
        self.log(f"resumed {self.resume_path}: epoch {self.epoch}, batch {self.batch}, step {self.step}")

    # ---- loop ------------------------------------------------------------------------------------------
    def run(self) -> TrainResult:
        cfg = self.config
        (self.out_dir / "train_config.json").write_text(json.dumps(train_config_to_dict(cfg), indent=1) + "\n")
        budget = cfg.run.max_minutes * 60.0  # counted from the Trainer's construction (data prep included)
        loop_start = time.perf_counter()
        records: list[dict[str, Any]] = []
        last = self.out_dir / "last.pt"
        self.log(self._summary())
        while self.epoch < cfg.epochs:
            lr = self.schedule.set_epoch(self.epoch)
            stop = False
            for batch in self._loader():
                record = self._train_step(batch, lr)
                records.append(record)
                self._progress(record)
                now = time.perf_counter()
                mean_step = (now - loop_start) / len(records)
                if budget and now - self.start_time + mean_step > budget:
                    stop = True
                    if self.batch < self.batches_per_epoch:
                        self.log(f"time budget of {cfg.run.max_minutes:g} min reached at step {self.step}: "
                                 f"checkpoint {last}; continue with --resume {last}")
                        return self._result(self._save(last), records, finished=False)
            self._end_epoch()
            numbered = self.epoch % cfg.run.save_every == 0 or self.epoch == cfg.epochs
            if numbered:
                self._save(self.out_dir / f"checkpoint_epoch_{self.epoch}.pt")
            if numbered or stop:
                self._save(last)
            if stop and self.epoch < cfg.epochs:
                self.log(f"time budget of {cfg.run.max_minutes:g} min reached after epoch {self.epoch}: "
                         f"continue with --resume {last}")
                return self._result(last, records, finished=False)
        final = self._save(self.out_dir / "final.pt")
        self.log(f"done: {self.epoch} epochs, {self.step} steps, last epoch's mean loss {self.last_loss}; {final}")
        return self._result(final, records, finished=True)

    def _loader(self) -> DataLoader:
        cfg = self.config
        self.dataset.set_epoch(self.epoch)
        order = torch.randperm(len(self.dataset), generator=epoch_generator(cfg.seed, self.epoch)).tolist()
        b = cfg.batch_size
        batches = [order[i * b:(i + 1) * b] for i in range(self.batches_per_epoch)][self.batch:]
        workers = cfg.data.workers
        return DataLoader(self.dataset, batch_sampler=batches, num_workers=workers,
                          generator=epoch_generator(cfg.seed, self.epoch), worker_init_fn=_worker_init,
                          pin_memory=self.device.type == "cuda", prefetch_factor=2 if workers else None)

    def _loss(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, Tensor]]:
        flow, intrinsics, target = batch["flow"], batch["intrinsics"], batch["target"]
        with autocast(self.device, self.amp_dtype):
            if self.semantic is None:
                translations, rotations = self.model(flow, intrinsics)
                return mvoformer_loss(translations, rotations, target)
            with torch.no_grad():  # frozen, left in train mode as the official training does
                tokens = self.semantic.train()(torch.cat([batch["img1"], batch["img2"]]))  # (2B, C, h, w)
            tokens_prev, tokens_cur = tokens.chunk(2)
            translations, rotations, uncertainty = self.model(flow, intrinsics, tokens_prev, tokens_cur)
            similarity, valid = token_similarity(tokens_cur, tokens_prev, flow)
            return mvoformer_loss(translations, rotations, target, uncertainty, similarity, valid)

    def _train_step(self, batch: dict[str, Tensor], lr: float) -> dict[str, Any]:
        t0 = time.perf_counter()
        batch = {k: v.to(self.device, non_blocking=True) for k, v in batch.items()}
        self.model.train()
        total, parts = self._loss(batch)
        self.optimizer.zero_grad(set_to_none=True)
        if self.scaler is not None:
            self.scaler.scale(total).backward()
            self.scaler.unscale_(self.optimizer)
        else:
            total.backward()
        norm = float(torch.nn.utils.clip_grad_norm_(self.params, max_norm=self.config.optimizer.grad_clip))
        skipped = not math.isfinite(norm)
        if skipped:
            self.optimizer.zero_grad(set_to_none=True)
        elif self.scaler is not None:
            self.scaler.step(self.optimizer)
        else:
            self.optimizer.step()
        if self.scaler is not None:
            self.scaler.update()
        self.batch += 1
        self.step += 1
        loss = float(total.detach())
        if math.isfinite(loss):
            self.epoch_loss[0] += loss
            self.epoch_loss[1] += 1
        record = {"epoch": self.epoch + 1, "batch": self.batch, "step": self.step, "lr": lr, "loss": loss,
                  **{k: float(v.detach()) for k, v in parts.items()}, "grad_norm": norm, "skipped": skipped,
                  "seconds": time.perf_counter() - t0}
        with open(self.out_dir / LOG_NAME, "a") as f:
            f.write(json.dumps(record) + "\n")
        return record

    def _end_epoch(self) -> None:
        total, count = self.epoch_loss
        self.last_loss = total / count if count else float("nan")
        self.epoch += 1
        self.batch = 0
        self.epoch_loss = [0.0, 0]
        self.log(f"epoch {self.epoch}/{self.config.epochs}: mean loss {self.last_loss:.5f}")

    # ---- output ----------------------------------------------------------------------------------------
    def _save(self, path: Path) -> Path:
        cfg = self.config
        entries: dict[str, Any] = dict(
            train_config=train_config_to_dict(cfg), optimizer_state=self.optimizer.state_dict(),
            scheduler_state=self.schedule.state_dict(),
            scaler_state=self.scaler.state_dict() if self.scaler is not None else None,
            epoch=self.epoch, batch=self.batch, step=self.step, epoch_loss=list(self.epoch_loss),
            loss=self.last_loss, rng=rng_state(), data_fingerprint=self.index.fingerprint(),
            input_size=list(cfg.input_size),
            flow_source=cfg.data.flow.model_flow_source.value)
        if cfg.data.flow is not TrainingFlow.STORED:
            entries["dis"] = cfg.data.dis.to_manifest()
        if self.semantic is not None and hasattr(self.semantic, "backbone"):
            entries["dinov3_state"] = {k: v.detach().cpu() for k, v in self.semantic.backbone.state_dict().items()}
            entries["dinov3_config"] = config_to_dict(self.semantic.backbone.config)
        return save_checkpoint(path, build_payload(self.model.state_dict(), cfg.model, **entries))

    def _result(self, checkpoint: Path, records: list, finished: bool) -> TrainResult:
        return TrainResult(self.out_dir, checkpoint, self.epoch, self.step, finished, records)

    def _summary(self) -> str:
        cfg = self.config
        trainable = sum(p.numel() for p in self.params)
        total = sum(p.numel() for p in self.model.parameters())
        precision = "fp32" if self.amp_dtype is None else str(self.amp_dtype).replace("torch.", "")
        return (f"{cfg.name}: {'full' if cfg.semantic else 'flow-only'} model, {total:,} parameters "
                f"({trainable:,} trainable); {len(self.index.sequences)} sequences, {len(self.dataset)} samples "
                f"per epoch, {self.batches_per_epoch} batches of {cfg.batch_size}; input "
                f"{cfg.input_size[0]}x{cfg.input_size[1]}, flow {cfg.data.flow.value}; {self.device.type} "
                f"{precision}, {torch.get_num_threads()} threads; epochs {self.epoch + 1}..{cfg.epochs}")

    def _progress(self, record: dict[str, Any]) -> None:
        if record["step"] % self.config.run.log_every and record["batch"] != self.batches_per_epoch:
            return
        elapsed = time.perf_counter() - self.start_time
        left = (self.config.epochs - self.epoch) * self.batches_per_epoch - self.batch
        self.log(f"epoch {record['epoch']}/{self.config.epochs} batch {record['batch']}/{self.batches_per_epoch} "
                 f"step {record['step']}: loss {record['loss']:.5f} (trans {record['loss_trans']:.4f} rot "
                 f"{record['loss_rot']:.4f}) lr {record['lr']:.2e} {record['seconds']:.2f} s/step, "
                 f"{elapsed / 60:.1f} min, ~{left * record['seconds'] / 60:.1f} min left"
                 + (" [skipped: non-finite gradient]" if record["skipped"] else ""))


def _resume_config(config: TrainConfig | None, ckpt: dict[str, Any], source: str) -> TrainConfig:
    """The checkpoint's configuration, with the given one's run settings; other differences are refused."""
    saved = train_config_from_dict(ckpt["train_config"], f"{source}: train_config")
    if config is None:
        return saved
    mine, theirs = _flat(train_config_to_dict(config)), _flat(train_config_to_dict(saved))
    changed = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k)
                     and not k.startswith(tuple(c + "." for c in RESUMABLE_CHANGES) + RESUMABLE_CHANGES))
    if changed:
        raise ValueError(f"--resume {source}: the config differs from the checkpoint's in {', '.join(changed[:5])}"
                         f"{' ...' if len(changed) > 5 else ''} (only epochs, run.*, data.workers and "
                         "data.cache_dir may change)")
    data = dataclasses.replace(saved.data, workers=config.data.workers, cache_dir=config.data.cache_dir)
    return dataclasses.replace(saved, run=config.run, data=data, epochs=config.epochs)


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(d, dict):
        out = {}
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: json.dumps(d)}


def _truncate_log(path: Path, step: int) -> None:
    """Drop records past ``step`` (written after the checkpoint a run resumes from)."""
    if not path.is_file():
        return
    kept = [line for line in path.read_text().splitlines() if line.strip() and json.loads(line)["step"] <= step]
    path.write_text("".join(line + "\n" for line in kept))


def train(config: TrainConfig | None, out_dir: str | Path, resume: str | Path | None = None,
          semantic: torch.nn.Module | None = None, log: Callable[[str], None] = print) -> TrainResult:
    """Train (or resume) and return where it stopped. ``config`` None with ``resume``: the checkpoint's."""
    if config is None and resume is None:
        raise ValueError("train: give a config, a checkpoint to resume, or both")
    return Trainer(config, out_dir, resume, semantic, log).run()
