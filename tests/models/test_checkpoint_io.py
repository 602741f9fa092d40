"""The checkpoint I/O every loader shares: one error hierarchy."""

import pytest

pytest.importorskip("torch")

from mvoformer.models import checkpoint_error  # noqa: E402


def test_every_loader_raises_one_checkpoint_error():
    from mvoformer.models import checkpoint_format, dinov3, mvoformer, sea_raft, training, weights_file
    from mvoformer.models.mvoformer import checkpoint as mvoformer_checkpoint

    base = checkpoint_error.CheckpointError
    assert issubclass(base, ValueError)  # the CLIs print ValueErrors as one line, exit 2
    # The names each package exported before the hierarchy existed still import, as the one class ...
    assert sea_raft.CheckpointError is dinov3.CheckpointError is mvoformer.CheckpointError is base
    assert mvoformer_checkpoint.CheckpointError is base
    # ... or as subclasses where callers tell the cases apart.
    for sub in (training.TrainingCheckpointError, weights_file.WeightsFileError, checkpoint_format.ConfigError):
        assert issubclass(sub, base) and sub is not base
    error = weights_file.WeightsFileError("dir/x.pth", "no such file")
    assert str(error) == "dir/x.pth: no such file" and error.reason == "no such file"
