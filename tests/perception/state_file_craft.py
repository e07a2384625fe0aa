"""Writing ``torch.save``-format files byte by byte, to craft the model files a loader must
survive (negative strides, offsets past the storage, zero strides, bombs).

The layout is torch's: a zip archive (entries stored, not compressed) of ``<name>/data.pkl``
(a protocol-2 pickle whose tensors are ``torch._utils._rebuild_tensor_v2`` calls on
persistent storages), ``<name>/data/<key>`` (each storage's raw little-endian bytes) and
``<name>/byteorder``. A test checks that torch's own reader reads a benign crafted file to
the same tensors, so these are real torch files, not an imitation.
"""

from __future__ import annotations

import io
import struct
import zipfile
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class TensorSpec:
    """One tensor: its storage's key, its offset, size and stride (in elements)."""

    key: str
    size: tuple[int, ...]
    stride: tuple[int, ...]
    offset: int = 0
    numel: int | None = None  # the storage's element count named in the pickle (default: its)
    storage_class: str = "FloatStorage"


def _str(text: str) -> bytes:
    data = text.encode()
    return b"X" + struct.pack("<I", len(data)) + data


def _int(value: int) -> bytes:
    if -(2**31) <= value < 2**31:
        return b"J" + struct.pack("<i", value)
    data = value.to_bytes((value.bit_length() + 8) // 8, "little", signed=True)
    return b"\x8a" + bytes([len(data)]) + data  # LONG1


def _tuple(items: list[bytes]) -> bytes:
    return b"(" + b"".join(items) + b"t"


def _global(module: str, name: str) -> bytes:
    return b"c" + module.encode() + b"\n" + name.encode() + b"\n"


def _tensor(spec: TensorSpec, numel: int) -> bytes:
    persistent = _tuple(
        [
            _str("storage"),
            _global("torch", spec.storage_class),
            _str(spec.key),
            _str("cpu"),
            _int(numel),
        ]
    )
    args = _tuple(
        [
            persistent + b"Q",  # BINPERSID
            _int(spec.offset),
            _tuple([_int(v) for v in spec.size]),
            _tuple([_int(v) for v in spec.stride]),
            b"\x89",  # NEWFALSE: requires_grad
            _global("collections", "OrderedDict") + b")R",  # backward hooks: OrderedDict()
        ]
    )
    return _global("torch._utils", "_rebuild_tensor_v2") + args + b"R"


def _value(value: Any, storages: dict[str, np.ndarray]) -> bytes:
    if isinstance(value, TensorSpec):
        numel = value.numel if value.numel is not None else storages[value.key].size
        return _tensor(value, numel)
    if isinstance(value, str):
        return _str(value)
    if isinstance(value, bool):
        return b"\x88" if value else b"\x89"
    if isinstance(value, int):
        return _int(value)
    if isinstance(value, dict):
        items = b"".join(_value(k, storages) + _value(v, storages) for k, v in value.items())
        return b"}(" + items + b"u"
    raise TypeError(type(value))


def pickle_bytes(payload: dict[str, Any], storages: dict[str, np.ndarray]) -> bytes:
    """The protocol-2 pickle of ``payload`` (values: str, int, bool, dict, TensorSpec)."""
    return b"\x80\x02" + _value(payload, storages) + b"."


def archive_bytes(data_pkl: bytes, storages: dict[str, np.ndarray], name: str = "model") -> bytes:
    """The zip archive of a pickle and its storages' raw bytes."""
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as archive:
        archive.writestr(f"{name}/data.pkl", data_pkl)
        archive.writestr(f"{name}/byteorder", "little")
        archive.writestr(f"{name}/version", "3\n")
        for key, array in storages.items():
            archive.writestr(f"{name}/data/{key}", np.ascontiguousarray(array).tobytes())
    return out.getvalue()


def state_file_bytes(payload: dict[str, Any], storages: dict[str, np.ndarray]) -> bytes:
    """A whole ``torch.save``-format file of ``payload`` over ``storages``."""
    return archive_bytes(pickle_bytes(payload, storages), storages)
