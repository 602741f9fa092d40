"""Training: datasets in the official layout, augmentation, the two-stage recipe, resumable checkpoints.

Reading order: ``config`` (TrainConfig, the official hyperparameters as defaults) -> ``layout`` (index and
check a dataset) -> ``frames``, ``dis_cache`` (frames and DIS flow as the runtime prepares them) ->
``augment`` (RandomResizeCropV2, colour jitter) -> ``dataset`` (one sample) -> ``optim`` (official AdamW,
per-epoch cosine schedule) -> ``reproducibility`` -> ``weights`` (init_from) -> ``checkpoint`` (the file
format, ``read_training_checkpoint``) -> ``trainer`` (the loop). ``configs/`` holds ready recipes (data).
"""

from mvoformer.models.training.checkpoint import TrainingCheckpointError, read_training_checkpoint
from mvoformer.models.training.config import TrainConfig, TrainConfigError, load_train_config
from mvoformer.models.training.layout import TrainingDataError, index_datasets
from mvoformer.models.training.trainer import TrainResult, Trainer, train

__all__ = ["TrainConfig", "TrainConfigError", "TrainResult", "Trainer", "TrainingCheckpointError",
           "TrainingDataError", "index_datasets", "load_train_config", "read_training_checkpoint", "train"]
