"""Training configuration: a tree of frozen dataclasses, read from TOML or JSON with every key checked.

Defaults are the official recipe (``Configs/MVOFormer.yaml``, ``Tool/Utils/optimizer.py``,
``Tool/Utils/scheduler.py``, ``Tool/Train_Test/Trainer.py`` of github.com/Sun-Shun/MVOFormer): AdamW lr 5e-5,
weight decay 1e-4 (none on parameters whose name contains ``bias``), 3 cosine-shaped warm-up epochs from
1e-5, cosine to 1e-7, grad-norm clip 1.0, bf16 autocast where the device has it, batch 64, seed 666,
RandomResizeCropV2 (scale < 2.5) and colour jitter 0.2 / 0.2 / 0.1.

File layout (TOML; JSON the same as nested objects)::

    name = "stage1"          # top level: TrainConfig's scalar fields
    epochs = 200
    input_size = [480, 640]
    [model]                  # preset = "full" | "flow_only" | "tiny" | "tiny_flow_only", then any
    preset = "flow_only"     # MVOFormerConfig field as an override
    [data]                   # DataConfig; [data.dis] DISParams; [[data.datasets]] one table per dataset
    [augment]  [optimizer]  [schedule]  [run]

A key that is not a field, or a value of the wrong type, is a ``TrainConfigError`` naming the key.
"""

from __future__ import annotations

import dataclasses
import json
import math
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from types import NoneType, UnionType
from typing import Any

from mvoformer.models.mvoformer.config import MVOFormerConfig
from mvoformer.runtime.contract import FlowSource
from mvoformer.runtime.dis_flow import PRESETS as DIS_PRESETS
from mvoformer.runtime.dis_flow import DISParams
from mvoformer.runtime.limits import check_threads


class TrainConfigError(ValueError):
    """A training configuration that cannot be used; the one-line message names the key."""


class TrainingFlow(str, Enum):
    """Where training reads each pair's flow; the trained model's flow source follows from it."""

    STORED = "stored"  # the .npy files in {split}_{flow_dir}/<seq>/ (GT flow, precomputed Sea-RAFT, ...)
    DIS = "dis"  # runtime.dis_flow on the images at the input size, computed once into a cache
    DIS_ONLINE = "dis_online"  # runtime.dis_flow on every augmented pair (what the network sees)

    @property
    def model_flow_source(self) -> FlowSource:
        """The flow the exported model is fed at run time: stored flows stand for Sea-RAFT's."""
        return FlowSource.SEA_RAFT if self is TrainingFlow.STORED else FlowSource.DIS


class Precision(str, Enum):
    AUTO = "auto"  # bf16 autocast on a CUDA device that has bf16, else fp32
    FP32 = "fp32"
    BF16 = "bf16"  # autocast to bfloat16 (CUDA or CPU)
    FP16 = "fp16"  # CUDA only, with a GradScaler (the official fallback)


class TorchDevice(str, Enum):
    """The torch device of training (`runtime.providers.Device` names onnxruntime's execution providers)."""

    AUTO = "auto"
    CPU = "cpu"
    CUDA = "cuda"


# Official DATASET_INTRINSICS (Tool/Datasets/multi_dataset.py): fx, fy, cx, cy of each dataset's frames.
DATASET_INTRINSICS = {
    "tartanair": (320.0, 320.0, 320.0, 240.0),
    "tartanair_shibuya": (772.5483399593904, 772.5483399593904, 320.0, 180.0),
    "kitti": (707.0912, 707.0912, 601.8873, 183.1104),
    "euroc": (458.654, 457.296, 367.215, 248.375),
    "tum": (517.3, 516.5, 318.6, 255.3),
    "bonn": (517.3, 516.5, 318.6, 255.3),
    "ETH3D": (726.21081542969, 726.21081542969, 359.2048034668, 202.47247314453),
}
AUTO_INTRINSICS = "auto"  # per sequence: {split}_img/<seq>/intrinsics.txt, one line "fx fy cx cy"

MODEL_PRESETS = {
    "full": MVOFormerConfig.full,
    "flow_only": MVOFormerConfig.flow_only,
    "tiny": lambda: MVOFormerConfig.tiny(semantic=True),
    "tiny_flow_only": lambda: MVOFormerConfig.tiny(semantic=False),
}


@dataclass(frozen=True)
class DatasetSpec:
    """One entry of the official ``train_datasets`` list."""

    path: str  # a dataset root holding {split}_img/, {split}_pose/, ... or a glob of such roots
    type: str = AUTO_INTRINSICS  # a DATASET_INTRINSICS name, or "auto" (per-sequence intrinsics.txt)
    repeat: int = 1  # every pair is drawn this many times per epoch (official AugmentedRepeatDataset)
    intrinsics: tuple[float, float, float, float] | None = None  # fx fy cx cy for all its sequences

    def __post_init__(self) -> None:
        if not self.path:
            raise ValueError("path must not be empty")
        if self.type != AUTO_INTRINSICS and self.type not in DATASET_INTRINSICS:
            raise ValueError(f"type must be 'auto' or one of {', '.join(DATASET_INTRINSICS)}, got '{self.type}'")
        if self.repeat < 1:
            raise ValueError(f"repeat must be >= 1, got {self.repeat}")
        if self.intrinsics is not None and not (self.intrinsics[0] > 0 and self.intrinsics[1] > 0):
            raise ValueError(f"intrinsics fx, fy must be positive, got {self.intrinsics}")


@dataclass(frozen=True)
class DataConfig:
    datasets: tuple[DatasetSpec, ...] = ()
    split: str = "train"  # folder prefix: {split}_img, {split}_pose, {split}_{flow_dir}
    flow: TrainingFlow = TrainingFlow.STORED
    flow_dir: str = "flow_sea"  # stored flows live in {split}_{flow_dir}/<seq>/*.npy
    dis: DISParams = DISParams()  # DIS settings of flow = "dis" / "dis_online" (runtime.dis_flow)
    cache_dir: str = ""  # DIS flow cache; "" = <out>/dis_cache
    workers: int = 0  # DataLoader worker processes (0: load in the training process)

    def __post_init__(self) -> None:
        if self.workers < 0:
            raise ValueError(f"workers must be >= 0, got {self.workers}")
        check_threads(self.workers, "data.workers", zero_means_default=True)  # processes, bounded as threads are
        if self.dis.preset not in DIS_PRESETS:
            raise ValueError(f"dis.preset must be one of {', '.join(sorted(DIS_PRESETS))}, got '{self.dis.preset}'")


@dataclass(frozen=True)
class AugmentConfig:
    """Official RandomResizeCropV2 + ColorJitter (``Configs/MVOFormer.yaml: augmentation``)."""

    enabled: bool = True
    max_scale: float = 2.5  # per-axis resize factor drawn from U[1, max_scale)
    keep_center: bool = False  # False: the crop window is placed at random
    fix_ratio: bool = False  # True: one resize factor for both axes
    brightness: float = 0.2
    contrast: float = 0.2
    saturation: float = 0.1

    def __post_init__(self) -> None:
        if self.max_scale < 1:
            raise ValueError(f"max_scale must be >= 1, got {self.max_scale}")
        for name in ("brightness", "contrast", "saturation"):
            if not 0 <= getattr(self, name) < 1:
                raise ValueError(f"{name} must be in [0, 1), got {getattr(self, name)}")


@dataclass(frozen=True)
class OptimizerConfig:
    """The official AdamW (``Tool/Utils/optimizer.py``): no decay on parameters named ``*bias*``."""

    lr: float = 5e-5
    weight_decay: float = 1e-4
    betas: tuple[float, float] = (0.9, 0.999)
    eps: float = 1e-8
    grad_clip: float = 1.0  # max global grad norm; steps with a non-finite norm are skipped

    def __post_init__(self) -> None:
        if not self.lr > 0 or self.weight_decay < 0 or self.eps <= 0 or self.grad_clip <= 0:
            raise ValueError("lr, eps and grad_clip must be > 0 and weight_decay >= 0, got "
                             f"lr={self.lr}, eps={self.eps}, grad_clip={self.grad_clip}, "
                             f"weight_decay={self.weight_decay}")
        if not all(0 <= b < 1 for b in self.betas):
            raise ValueError(f"betas must be in [0, 1), got {self.betas}")


@dataclass(frozen=True)
class ScheduleConfig:
    """Per-epoch learning rate: cosine warm-up from warmup_init_lr, then cosine down to min_lr."""

    warmup_epochs: int = 3
    warmup_init_lr: float = 1e-5
    min_lr: float = 1e-7

    def __post_init__(self) -> None:
        if self.warmup_epochs < 0 or self.warmup_init_lr < 0 or self.min_lr < 0:
            raise ValueError("warmup_epochs, warmup_init_lr and min_lr must be >= 0")


@dataclass(frozen=True)
class RunConfig:
    """How and where a run executes; the only section a resumed run may change."""

    device: TorchDevice = TorchDevice.AUTO
    precision: Precision = Precision.AUTO
    threads: int = 0  # torch.set_num_threads; 0 keeps torch's default
    deterministic: bool = True  # torch.use_deterministic_algorithms (warn-only where no deterministic kernel)
    save_every: int = 5  # epochs between numbered checkpoints (official save_frequency)
    log_every: int = 10  # steps between progress lines
    max_minutes: float = 0.0  # stop at the first step boundary that would pass this budget; 0 = none

    def __post_init__(self) -> None:
        if self.threads < 0 or self.save_every < 1 or self.log_every < 1 or self.max_minutes < 0:
            raise ValueError("threads and max_minutes must be >= 0, save_every and log_every >= 1")
        check_threads(self.threads, "run.threads", zero_means_default=True)


@dataclass(frozen=True)
class TrainConfig:
    name: str = "mvoformer"
    model: MVOFormerConfig = field(default_factory=MVOFormerConfig.full)
    input_size: tuple[int, int] = (480, 640)  # (H, W) the network sees: frames, flow and intrinsics layer
    epochs: int = 50
    batch_size: int = 64
    seed: int = 666
    init_from: str = ""  # checkpoint to start from: ours or an official one (stage 2: the stage-1 model)
    resnet_weights: str = ""  # torchvision ImageNet ResNet file for the flow encoder (the official stage 1 start)
    dinov3_weights: str = ""  # full model: DINOv3 ViT-S/16 or ViT-S+/16 weights (frozen)
    data: DataConfig = DataConfig()
    augment: AugmentConfig = AugmentConfig()
    optimizer: OptimizerConfig = OptimizerConfig()
    schedule: ScheduleConfig = ScheduleConfig()
    run: RunConfig = RunConfig()

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError(f"epochs and batch_size must be >= 1, got {self.epochs} and {self.batch_size}")
        if not 0 <= self.seed < 2 ** 63:  # torch and numpy take 64-bit seeds
            raise ValueError(f"seed must be from 0 to 2**63 - 1, got {self.seed}")
        if min(self.input_size) < 32:
            raise ValueError(f"input_size must be at least 32 x 32, got {list(self.input_size)}")
        if self.schedule.warmup_epochs > self.epochs:
            raise ValueError(f"schedule.warmup_epochs ({self.schedule.warmup_epochs}) exceeds epochs ({self.epochs})")

    @property
    def semantic(self) -> bool:
        return self.model.semantic


# ---------------------------------------------------------------------------------------------------------
# dict <-> dataclass, with the key path in every message


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _coerce(tp: Any, value: Any, where: str) -> Any:
    """``value`` (parsed TOML / JSON) as an instance of the annotation ``tp``, or TrainConfigError."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, UnionType):
        options = typing.get_args(tp)
        if value is None and NoneType in options:
            return None
        errors = []
        for option in (o for o in options if o is not NoneType):
            try:
                return _coerce(option, value, where)
            except TrainConfigError as error:
                errors.append(str(error))
        raise TrainConfigError(errors[0])
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise TrainConfigError(f"{where} must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise TrainConfigError(f"{where} must be a list of {len(args)} values, got {len(value)}")
        return tuple(_coerce(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if isinstance(tp, type) and issubclass(tp, Enum):
        allowed = [m.value for m in tp]
        if value not in allowed:
            raise TrainConfigError(f"{where} must be one of {', '.join(map(str, allowed))}, got {value!r}")
        return tp(value)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, where)
    if tp is bool:
        if not isinstance(value, bool):
            raise TrainConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise TrainConfigError(f"{where} must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise TrainConfigError(f"{where} must be a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise TrainConfigError(f"{where} must be a string, got {value!r}")
        return value
    raise TypeError(f"config field type {_type_name(tp)} at {where} is not supported")  # a bug of ours


def _key(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _build(cls: type, data: Any, where: str) -> Any:
    if not isinstance(data, Mapping):
        raise TrainConfigError(f"{where or 'config'} must be a table of keys, got {data!r}")
    if cls is MVOFormerConfig:
        return _model_config(data, where)
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = [k for k in data if k not in names]
    if unknown:
        raise TrainConfigError(f"unknown key{'s' if len(unknown) > 1 else ''} "
                               f"{', '.join(repr(_key(where, k)) for k in unknown)} (known: {', '.join(names)})")
    kwargs = {k: _coerce(hints[k], v, _key(where, k)) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except ValueError as error:
        raise TrainConfigError(f"{where or 'config'}: {error}") from None


def _model_config(data: Mapping[str, Any], where: str) -> MVOFormerConfig:
    """[model]: an optional ``preset`` (default "full"), then MVOFormerConfig fields as overrides."""
    data = dict(data)
    preset = data.pop("preset", "full")
    if preset not in MODEL_PRESETS:
        raise TrainConfigError(f"{where}.preset must be one of {', '.join(MODEL_PRESETS)}, got {preset!r}")
    base = MODEL_PRESETS[preset]()
    hints = typing.get_type_hints(MVOFormerConfig)
    names = [f.name for f in dataclasses.fields(MVOFormerConfig)]
    unknown = [k for k in data if k not in names]
    if unknown:
        raise TrainConfigError(f"unknown key{'s' if len(unknown) > 1 else ''} "
                               f"{', '.join(repr(_key(where, k)) for k in unknown)} "
                               f"(known: preset, {', '.join(names)})")
    overrides = {k: _coerce(hints[k], v, _key(where, k)) for k, v in data.items()}
    try:
        return dataclasses.replace(base, **overrides)
    except ValueError as error:
        raise TrainConfigError(f"{where}: {error}") from None


def train_config_from_dict(data: Mapping[str, Any], source: str = "config") -> TrainConfig:
    """A TrainConfig from nested plain values (a parsed file or a checkpoint's ``train_config``);
    errors read ``<source>: <key> must be ...``."""
    try:
        return _build(TrainConfig, data, "")
    except TrainConfigError as error:
        raise TrainConfigError(f"{source}: {error}") from None


def _plain(value: Any) -> Any:
    if isinstance(value, Enum):
        return value.value
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def train_config_to_dict(config: TrainConfig) -> dict[str, Any]:
    """Plain nested values (JSON- and weights_only-safe); ``train_config_from_dict`` reads them back.

    ``None`` fields are left out (TOML has no null; an absent key keeps its default None).
    """
    def drop_none(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: drop_none(x) for k, x in v.items() if x is not None}
        if isinstance(v, list):
            return [drop_none(x) for x in v]
        return v

    out = drop_none(_plain(config))
    out["model"] = {"preset": "full", **out["model"]}  # every field explicit: the preset adds nothing
    return out


def parse_value(text: str) -> Any:
    """A command-line override value: a TOML value (``1e-4``, ``true``, ``[240, 320]``, ``"x"``), else the text."""
    import tomllib

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Set dotted keys (``optimizer.lr``) in a nested dict; the result is validated by the loader."""
    out = json.loads(json.dumps(data))  # deep copy of plain values
    for dotted, value in overrides.items():
        node = out
        *parents, last = dotted.split(".")
        for part in parents:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise TrainConfigError(f"override {dotted}: '{part}' is not a table")
            node = child
        node[last] = value
    return out


BUNDLED_RECIPES = Path(__file__).parent / "configs"


def bundled_recipes() -> list[str]:
    return sorted(p.stem for p in BUNDLED_RECIPES.glob("*.toml"))


def read_config_file(path: str | Path) -> dict[str, Any]:
    """The nested dict of a .toml or .json training configuration file, or of a bundled recipe by name
    (``default_model``, ``mvoformer_stage1``, ``mvoformer_stage2``: ``configs/<name>.toml``)."""
    path = Path(path)
    if not path.is_file() and path.name == str(path) and (BUNDLED_RECIPES / f"{path}.toml").is_file():
        path = BUNDLED_RECIPES / f"{path}.toml"
    if not path.is_file():
        raise TrainConfigError(f"{path}: no such config file (bundled recipes: {', '.join(bundled_recipes())})")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise TrainConfigError(f"{path}: not a text file (a recipe is TOML or JSON)") from None
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise TrainConfigError(f"{path}: not valid JSON ({error})") from None
    else:
        try:
            import tomllib
        except ModuleNotFoundError:  # Python 3.10
            raise TrainConfigError(f"{path}: TOML needs Python >= 3.11; write the config as .json") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as error:
            raise TrainConfigError(f"{path}: not valid TOML ({error})") from None
    if not isinstance(data, dict):
        raise TrainConfigError(f"{path}: the top level must be a table of keys")
    return data


def load_train_config(path: str | Path, overrides: Mapping[str, Any] | None = None) -> TrainConfig:
    """Read, override (dotted keys) and validate a training configuration file."""
    data = read_config_file(path)
    if overrides:
        data = apply_overrides(data, overrides)
    return train_config_from_dict(data, str(path))
