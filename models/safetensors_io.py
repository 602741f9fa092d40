"""A small reader and writer of the safetensors format (huggingface/safetensors), numpy + json only.

Format: an 8-byte little-endian header length N, N bytes of JSON
``{name: {"dtype": "F32", "shape": [...], "data_offsets": [begin, end]}, "__metadata__": {str: str}}``,
then the tensor bytes (little-endian, C order), offsets relative to the end of the header. Written here
rather than adding the ``safetensors`` dependency for the HF hub files of Sea-RAFT and DINOv3.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

# safetensors dtype name -> (numpy dtype of the raw bytes, torch dtype). BF16 has no numpy dtype: its
# bytes are read as uint16 and reinterpreted.
DTYPES: dict[str, tuple[str, torch.dtype]] = {
    "F64": ("<f8", torch.float64),
    "F32": ("<f4", torch.float32),
    "F16": ("<f2", torch.float16),
    "BF16": ("<u2", torch.bfloat16),
    "I64": ("<i8", torch.int64),
    "I32": ("<i4", torch.int32),
    "I16": ("<i2", torch.int16),
    "I8": ("i1", torch.int8),
    "U8": ("u1", torch.uint8),
    "BOOL": ("?", torch.bool),
}
NAMES = {torch_dtype: name for name, (_, torch_dtype) in DTYPES.items()}
MAX_HEADER = 100_000_000  # the reference implementation's limit


class SafetensorsError(ValueError):
    """A file that is not valid safetensors."""


def read_safetensors(path: str | Path) -> tuple[dict[str, Tensor], dict[str, str]]:
    """Tensors and metadata of a safetensors file. Raises SafetensorsError naming the file and problem."""
    path = Path(path)
    data = path.read_bytes()
    if len(data) < 8:
        raise SafetensorsError(f"{path.name}: not a safetensors file ({len(data)} bytes, no header)")
    (n,) = struct.unpack("<Q", data[:8])
    if n > MAX_HEADER or 8 + n > len(data):
        raise SafetensorsError(f"{path.name}: not a safetensors file (header length {n} for {len(data)} bytes)")
    try:
        header = json.loads(data[8 : 8 + n].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SafetensorsError(f"{path.name}: safetensors header is not JSON ({e})") from None
    if not isinstance(header, dict):
        raise SafetensorsError(f"{path.name}: safetensors header is not a JSON object")
    metadata = header.pop("__metadata__", None) or {}
    body = memoryview(data)[8 + n :]
    tensors = {}
    for name, entry in header.items():
        tensors[name] = _tensor(path.name, name, entry, body)
    return tensors, metadata


def _tensor(file: str, name: str, entry: object, body: memoryview) -> Tensor:
    try:
        dtype, shape, (begin, end) = entry["dtype"], list(entry["shape"]), entry["data_offsets"]
    except (TypeError, KeyError, ValueError):
        raise SafetensorsError(f"{file}: malformed header entry for {name!r}: {entry!r}") from None
    if dtype not in DTYPES:
        raise SafetensorsError(f"{file}: tensor {name!r} has unsupported dtype {dtype!r}")
    np_dtype, torch_dtype = DTYPES[dtype]
    count = int(np.prod(shape, dtype=np.int64))
    if not (0 <= begin <= end <= len(body)) or end - begin != count * np.dtype(np_dtype).itemsize:
        raise SafetensorsError(f"{file}: tensor {name!r} ({dtype} {shape}) has bad data_offsets {[begin, end]}")
    array = np.frombuffer(body[begin:end], dtype=np_dtype, count=count).reshape(shape)
    tensor = torch.from_numpy(array.copy())
    return tensor.view(torch.bfloat16) if dtype == "BF16" else tensor


def write_safetensors(path: str | Path, tensors: dict[str, Tensor], metadata: dict[str, str] | None = None) -> None:
    """Write ``tensors`` (any shapes, the dtypes in DTYPES) as a safetensors file, in the given order."""
    header: dict[str, object] = {}
    if metadata:
        header["__metadata__"] = {str(k): str(v) for k, v in metadata.items()}
    chunks, offset = [], 0
    for name, tensor in tensors.items():
        if tensor.dtype not in NAMES:
            raise SafetensorsError(f"cannot write tensor {name!r}: dtype {tensor.dtype} is not supported")
        t = tensor.detach().cpu().contiguous()
        raw = (t.view(torch.uint16) if t.dtype == torch.bfloat16 else t).numpy()
        blob = raw.astype(raw.dtype.newbyteorder("<"), copy=False).tobytes()
        header[name] = {"dtype": NAMES[t.dtype], "shape": list(t.shape), "data_offsets": [offset, offset + len(blob)]}
        chunks.append(blob)
        offset += len(blob)
    encoded = json.dumps(header, separators=(",", ":")).encode("utf-8")
    encoded += b" " * (-len(encoded) % 8)  # the reference writer pads the header to 8 bytes
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(encoded)))
        f.write(encoded)
        for blob in chunks:
            f.write(blob)
