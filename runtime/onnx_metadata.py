"""The ``metadata_props`` of an ONNX file, read from its protobuf bytes (the runtime has no onnx package).

An ONNX file is a serialized ``ModelProto``: a sequence of fields, each a varint key (field number << 3 |
wire type) and a value. ``metadata_props`` is field 14, a repeated ``StringStringEntryProto`` whose key
and value are its fields 1 and 2. Every other field is skipped by its length, so the graph (field 7,
nearly all of a 200 MB file) costs one seek.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import BinaryIO, Iterator

METADATA_PROPS = 14  # ModelProto.metadata_props
ENTRY_KEY, ENTRY_VALUE = 1, 2  # StringStringEntryProto.key, .value
VARINT, FIXED64, LENGTH, FIXED32 = 0, 1, 2, 5  # the wire types ONNX files use
MAX_VARINT_BYTES = 10


class OnnxFormatError(ValueError):
    """Bytes that are no serialized ModelProto; the message is a short reason."""


def _varint(read: BinaryIO) -> int:
    value = 0
    for i in range(MAX_VARINT_BYTES):
        byte = read.read(1)
        if not byte:
            raise OnnxFormatError("truncated")
        value |= (byte[0] & 0x7F) << (7 * i)
        if byte[0] < 0x80:
            return value
    raise OnnxFormatError("a field key longer than any varint")


def _fields(stream: BinaryIO, end: int) -> Iterator[tuple[int, int]]:
    """(field number, size) of every length-delimited field up to ``end``, the stream at its value (the
    caller reads or skips it); the other fields are skipped here."""
    while stream.tell() < end:
        number, wire = divmod(_varint(stream), 8)
        if wire == VARINT:
            _varint(stream)
        elif wire in (FIXED64, FIXED32, LENGTH):
            size = 8 if wire == FIXED64 else 4 if wire == FIXED32 else _varint(stream)
            if stream.tell() + size > end:
                raise OnnxFormatError("truncated")
            if wire == LENGTH:
                yield number, size
            else:
                stream.seek(size, os.SEEK_CUR)
        else:
            raise OnnxFormatError(f"wire type {wire} of field {number} is not protobuf's")


def _entry(data: bytes) -> tuple[str, str]:
    texts = {ENTRY_KEY: "", ENTRY_VALUE: ""}
    stream = io.BytesIO(data)
    for number, size in _fields(stream, len(data)):
        chunk = stream.read(size)
        if number in texts:
            try:
                texts[number] = chunk.decode("utf-8")
            except UnicodeDecodeError:
                raise OnnxFormatError("a metadata entry that is not UTF-8 text") from None
    return texts[ENTRY_KEY], texts[ENTRY_VALUE]


def read_metadata_props(path: str | Path) -> dict[str, str]:
    """{key: value} of the file's ``metadata_props``; `OnnxFormatError` for bytes that are no ModelProto."""
    props: dict[str, str] = {}
    with open(path, "rb") as stream:
        end = os.fstat(stream.fileno()).st_size
        for number, size in _fields(stream, end):
            if number == METADATA_PROPS:
                key, value = _entry(stream.read(size))
                props[key] = value
            else:
                stream.seek(size, os.SEEK_CUR)
    return props
