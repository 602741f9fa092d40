"""Reading a weights file, the one way every loader of the project does it.

``.safetensors`` through our own reader; anything else with ``torch.load(weights_only=True)`` (never
unpickling code), with numpy scalars allowed because training scripts often store ``best_result`` or
``epoch`` as numpy numbers beside the weights. Failures are one ``WeightsFileError`` whose ``reason``
is a short line, so each loader can name the file and its role in its own message.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from mvoformer.models.safetensors_io import SafetensorsError, read_safetensors


class WeightsFileError(ValueError):
    def __init__(self, path: Path, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path, self.reason = path, reason


def _numpy_scalar_globals() -> list:
    import numpy as np

    core = getattr(np, "_core", None) or np.core  # numpy 2 renamed np.core
    dtypes = [type(np.dtype(t)) for t in (np.float64, np.float32, np.int64, np.int32, np.bool_)]
    return [core.multiarray.scalar, np.dtype, *dtypes]


def _first_line(error: BaseException) -> str:
    lines = [line.strip() for line in str(error).splitlines() if line.strip()] or [type(error).__name__]
    # weights_only refusals bury the class they refused a few lines down: that line says most; otherwise
    # the first sentence (torch follows it with a paragraph of advice)
    return next((line for line in lines if "Unsupported global" in line), lines[0].split(". ")[0])


def load_weights_file(path: str | os.PathLike) -> object:
    """The object stored in ``path``: a dict of tensors for safetensors, whatever torch.save wrote otherwise.

    Raises ``WeightsFileError`` with reason "no such file" or "not a readable checkpoint (...)".
    """
    path = Path(path)
    if not path.is_file():
        raise WeightsFileError(path, "no such file")
    if path.suffix == ".safetensors":
        try:
            return read_safetensors(path)[0]
        except SafetensorsError as error:
            raise WeightsFileError(path, f"not a readable checkpoint ({str(error).removeprefix(path.name + ': ')})"
                                   ) from None
    try:
        with torch.serialization.safe_globals(_numpy_scalar_globals()):
            return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # pickle, zip and weights_only refusals alike: the file is not ours to read
        raise WeightsFileError(path, f"not a readable checkpoint ({_first_line(error)})") from None
