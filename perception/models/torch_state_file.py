"""Reading a ``torch.save`` file of tensors without torch, and without running its code.

:func:`read_state_file` reads the zip archive ``torch.save`` writes with a restricted
unpickler that knows only a tensor's rebuild, float storages and ``OrderedDict`` (what a
``state_dict`` in a plain dict is made of), never importing or calling anything else; the
tensors come back as numpy arrays. A file holding anything else raises
:class:`UnsupportedStateFile` (the caller may then try ``torch.load(weights_only=True)``).
"""

from __future__ import annotations

import collections
import math
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from perception.errors import PerceptionError


class UnsupportedStateFile(PerceptionError):
    """The file holds something the restricted reader does not know (torch reads it)."""


_STORAGE_DTYPES: dict[str, type[np.generic]] = {
    "FloatStorage": np.float32,
    "DoubleStorage": np.float64,
}


class _Storage:
    """A ``torch.<dtype>Storage`` named in the pickle: only its dtype matters here."""

    def __init__(self, dtype: type[np.generic]) -> None:
        self.dtype = dtype


def _rebuild_tensor_v2(
    storage: np.ndarray,
    offset: int,
    size: tuple[int, ...],
    stride: tuple[int, ...],
    requires_grad: bool = False,
    backward_hooks: Any = None,
    metadata: Any = None,
) -> np.ndarray:
    """What ``torch._utils._rebuild_tensor_v2`` builds, as a numpy array (a copy)."""
    del requires_grad, backward_hooks, metadata
    itemsize = storage.itemsize
    end = offset + sum((n - 1) * st for n, st in zip(size, stride, strict=True)) + 1
    if offset < 0 or (math.prod(size) > 0 and end > storage.size):
        raise pickle.UnpicklingError("a tensor reaches beyond its storage")
    view = np.lib.stride_tricks.as_strided(
        storage[offset:], shape=tuple(size), strides=tuple(st * itemsize for st in stride)
    )
    return np.array(view)


class _StateUnpickler(pickle.Unpickler):
    """Only what a ``state_dict`` in a plain dict is made of; anything else is
    :class:`UnsupportedStateFile` (never imported, never called)."""

    def __init__(self, file: Any, archive: zipfile.ZipFile, prefix: str, little: bool) -> None:
        super().__init__(file)
        self._archive, self._prefix, self._little = archive, prefix, little

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return _rebuild_tensor_v2
        if (module, name) == ("collections", "OrderedDict"):
            return collections.OrderedDict
        if module == "torch" and name in _STORAGE_DTYPES:
            return _Storage(_STORAGE_DTYPES[name])
        raise UnsupportedStateFile(f"{module}.{name}")

    def persistent_load(self, pid: Any) -> np.ndarray:
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"):
            raise UnsupportedStateFile(f"persistent id {pid!r}")
        storage_type, key, _location, numel = pid[1:]
        if not isinstance(storage_type, _Storage):
            raise UnsupportedStateFile(f"storage {storage_type!r}")
        dtype = np.dtype(storage_type.dtype).newbyteorder("<" if self._little else ">")
        data = self._archive.read(f"{self._prefix}/data/{key}")
        array = np.frombuffer(data, dtype=dtype, count=int(numel))
        return array.astype(array.dtype.newbyteorder("="))


def read_state_file(path: Path) -> Any:
    """The object a ``torch.save`` zip file holds, tensors as numpy arrays."""
    if not zipfile.is_zipfile(path):
        raise UnsupportedStateFile("not a zip archive (an old torch format)")
    with zipfile.ZipFile(path) as archive:
        pickles = [n for n in archive.namelist() if n.endswith("/data.pkl")]
        if len(pickles) != 1:
            raise pickle.UnpicklingError("no single data.pkl in the archive")
        prefix = pickles[0][: -len("/data.pkl")]
        names = set(archive.namelist())
        order = f"{prefix}/byteorder"
        little = archive.read(order).decode().strip() != "big" if order in names else True
        with archive.open(pickles[0]) as file:
            return _StateUnpickler(file, archive, prefix, little).load()


def as_array(value: Any) -> np.ndarray:
    """``value`` (an array from :func:`read_state_file`, or a tensor from ``torch.load``) as
    a numpy array."""
    if isinstance(value, np.ndarray):
        return value
    return np.asarray(value.detach().cpu().numpy())  # a tensor from torch.load
