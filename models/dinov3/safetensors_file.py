"""Read a ``.safetensors`` file (the Hugging Face hub's weight format) without the safetensors package.

The format is public and small: 8 bytes little-endian header length N, N bytes of JSON mapping each
tensor name to ``{"dtype", "shape", "data_offsets": [begin, end]}`` (offsets into the byte buffer after
the header), an optional ``"__metadata__"`` entry, then the raw little-endian tensor bytes.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import torch
from torch import Tensor

_DTYPES = {"F64": torch.float64, "F32": torch.float32, "F16": torch.float16, "BF16": torch.bfloat16,
           "I64": torch.int64, "I32": torch.int32, "I16": torch.int16, "I8": torch.int8, "U8": torch.uint8,
           "BOOL": torch.bool}


class SafetensorsError(ValueError):
    """The file is not a readable safetensors file; the message names the file and the problem."""


def read_safetensors(path: str | Path) -> dict[str, Tensor]:
    """All tensors of the file, on the CPU, in the header's order."""
    data = Path(path).read_bytes()
    if len(data) < 8:
        raise SafetensorsError(f"{path}: too short for a safetensors file ({len(data)} bytes)")
    (header_len,) = struct.unpack("<Q", data[:8])
    if 8 + header_len > len(data):
        raise SafetensorsError(f"{path}: header length {header_len} runs past the end of the file")
    try:
        header = json.loads(data[8:8 + header_len])
    except ValueError as err:
        raise SafetensorsError(f"{path}: header is not JSON ({err})") from None
    buffer = memoryview(data)[8 + header_len:]
    tensors = {}
    for name, entry in header.items():
        if name == "__metadata__":
            continue
        if entry.get("dtype") not in _DTYPES:
            raise SafetensorsError(f"{path}: tensor {name} has unsupported dtype {entry.get('dtype')!r}")
        begin, end = entry["data_offsets"]
        dtype = _DTYPES[entry["dtype"]]
        raw = bytearray(buffer[begin:end])  # a writable copy: torch.frombuffer warns on read-only memory
        flat = torch.frombuffer(raw, dtype=dtype) if raw else torch.empty(0, dtype=dtype)
        if flat.numel() != _numel(entry["shape"]):
            raise SafetensorsError(f"{path}: tensor {name} holds {flat.numel()} values for shape {entry['shape']}")
        tensors[name] = flat.reshape(entry["shape"])
    return tensors


def _numel(shape: list[int]) -> int:
    n = 1
    for d in shape:
        n *= d
    return n
