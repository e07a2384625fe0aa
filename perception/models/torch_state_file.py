"""Reading a ``torch.save`` file of tensors without torch, and without running its code.

:func:`read_state_file` reads the zip archive ``torch.save`` writes with a restricted
unpickler that knows only a tensor's rebuild, float storages and ``OrderedDict`` (what a
``state_dict`` in a plain dict is made of), never importing or calling anything else; the
tensors come back as numpy arrays. A file naming another of torch's names (another dtype's
storage, another rebuild) raises :class:`UnsupportedStateFile`, any other name
``pickle.UnpicklingError``: either way the file is refused (the detector's loader hands
nothing to ``torch.load``, whose tensors this module could not check).

A model file is input like any other: whatever its bytes, reading it neither crashes the
process nor allocates more than a small multiple of its size. Before anything is built:

- the file is at most :data:`MAX_FILE_B`; every archive entry read declares at most the
  archive's own size, compressed and uncompressed (no compression bomb, no read of a
  declared gigabyte), and the entries read add up to at most that;
- the pickle is scanned first (``pickletools.genops``, which checks every counted argument
  against the bytes there are): only the opcodes a ``torch.save`` of a plain dict writes are
  accepted (no byte strings the unpickler would allocate by their declared length, no text
  numbers), and memo indices stay below :data:`MAX_MEMO`;
- every storage is read once, its bytes exactly ``numel`` items of its dtype;
- every tensor is checked against its storage before it is viewed: a storage the reader made
  (float32 or float64), a non-negative integer offset, at most :data:`MAX_DIMS` dimensions
  of non-negative integer sizes and strides, its last element inside the storage and no more
  elements than the storage holds; the tensors built add up to at most
  :data:`REBUILT_PER_FILE_B` bytes per byte of the file.

A file that breaks one of these raises ``pickle.UnpicklingError`` with the reason.
"""

from __future__ import annotations

import collections
import io
import math
import pickle
import pickletools
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from perception.errors import PerceptionError


class UnsupportedStateFile(PerceptionError):
    """The file holds one of torch's names the restricted reader does not know."""


#: The largest model file read [bytes] (the shipped model has 120 KB).
MAX_FILE_B = 64 * 2**20
#: The most dimensions a tensor may have.
MAX_DIMS = 8
#: The largest memo index the pickle may use (torch's pickle numbers its objects from 0).
MAX_MEMO = 2**20
#: Bytes of tensors built per byte of the file, at most (a tensor sharing its storage with
#: another counts each time it is built).
REBUILT_PER_FILE_B = 2

_STORAGE_DTYPES: dict[str, type[np.generic]] = {
    "FloatStorage": np.float32,
    "DoubleStorage": np.float64,
}

#: The pickle opcodes of a ``torch.save`` of a dict of tensors, strings, numbers and dicts
#: (protocol 2), and nothing else.
_OPCODES = frozenset(
    {
        "PROTO",
        "STOP",
        "MARK",
        "EMPTY_DICT",
        "EMPTY_LIST",
        "EMPTY_TUPLE",
        "TUPLE",
        "TUPLE1",
        "TUPLE2",
        "TUPLE3",
        "SETITEM",
        "SETITEMS",
        "APPEND",
        "APPENDS",
        "BINPUT",
        "LONG_BINPUT",
        "BINGET",
        "LONG_BINGET",
        "BINUNICODE",
        "SHORT_BINUNICODE",
        "BININT",
        "BININT1",
        "BININT2",
        "LONG1",
        "BINFLOAT",
        "NONE",
        "NEWTRUE",
        "NEWFALSE",
        "GLOBAL",
        "BINPERSID",
        "REDUCE",
        "BUILD",
    }
)


class _Storage:
    """A ``torch.<dtype>Storage`` named in the pickle: only its dtype matters here."""

    def __init__(self, dtype: type[np.generic]) -> None:
        self.dtype = dtype


def _ints(value: Any, what: str) -> tuple[int, ...]:
    if not isinstance(value, tuple) or len(value) > MAX_DIMS:
        raise pickle.UnpicklingError(f"a tensor's {what} is not a tuple of <= {MAX_DIMS} ints")
    if not all(type(v) is int and v >= 0 for v in value):
        raise pickle.UnpicklingError(f"a tensor's {what} {value!r}: expected integers >= 0")
    return value


def _scan(data: bytes) -> None:
    """Refuse a pickle with an opcode a state file does not use or a memo index out of range
    (``genops`` itself refuses an argument longer than the bytes left)."""
    try:
        for opcode, arg, _ in pickletools.genops(data):
            if opcode.name not in _OPCODES:
                raise pickle.UnpicklingError(f"pickle opcode {opcode.name} in a state file")
            if opcode.name in ("BINPUT", "LONG_BINPUT", "BINGET", "LONG_BINGET"):
                if not (isinstance(arg, int) and 0 <= arg < MAX_MEMO):
                    raise pickle.UnpicklingError(f"pickle memo index {arg} out of range")
    except (ValueError, TypeError) as exc:  # genops: truncated or malformed
        raise pickle.UnpicklingError(f"malformed pickle ({exc})") from None


class _StateUnpickler(pickle.Unpickler):
    """Only what a ``state_dict`` in a plain dict is made of; anything else is
    :class:`UnsupportedStateFile` (never imported, never called)."""

    def __init__(self, data: bytes, archive: _Archive) -> None:
        super().__init__(io.BytesIO(data))
        self._archive = archive
        self._storages: dict[str, np.ndarray] = {}
        self._rebuilt_b = 0

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return self._rebuild_tensor_v2
        if (module, name) == ("collections", "OrderedDict"):
            return collections.OrderedDict
        if module == "torch" and name in _STORAGE_DTYPES:
            return _Storage(_STORAGE_DTYPES[name])
        if module == "torch" or module.startswith("torch."):  # another dtype or rebuild
            raise UnsupportedStateFile(f"{module}.{name}")
        raise pickle.UnpicklingError(f"the pickle names {module}.{name}: not a state file")

    def persistent_load(self, pid: Any) -> np.ndarray:
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"):
            raise UnsupportedStateFile(f"persistent id {pid!r}")
        storage_type, key, _location, numel = pid[1:]
        if not isinstance(storage_type, _Storage):
            raise UnsupportedStateFile(f"storage {storage_type!r}")
        if not isinstance(key, str) or type(numel) is not int or numel < 0:
            raise pickle.UnpicklingError(f"a storage of key {key!r} and {numel!r} elements")
        known = self._storages.get(key)
        if known is not None:
            if known.dtype != storage_type.dtype or known.size != numel:
                raise pickle.UnpicklingError(f"storage {key!r} named with two layouts")
            return known
        dtype = np.dtype(storage_type.dtype).newbyteorder("<" if self._archive.little else ">")
        data = self._archive.read(f"data/{key}")
        if len(data) != numel * dtype.itemsize:
            raise pickle.UnpicklingError(
                f"storage {key!r}: {len(data)} bytes for {numel} elements of {dtype.itemsize}"
            )
        array = np.frombuffer(data, dtype=dtype).astype(dtype.newbyteorder("="))
        array.setflags(write=False)
        self._storages[key] = array
        return array

    def _rebuild_tensor_v2(
        self,
        storage: Any,
        offset: Any,
        size: Any,
        stride: Any,
        requires_grad: Any = False,
        backward_hooks: Any = None,
        metadata: Any = None,
    ) -> np.ndarray:
        """What ``torch._utils._rebuild_tensor_v2`` builds, as a numpy array (a copy),
        checked against its storage first (see the module docstring)."""
        del requires_grad, backward_hooks, metadata
        if not (
            isinstance(storage, np.ndarray) and any(storage is s for s in self._storages.values())
        ):
            raise pickle.UnpicklingError("a tensor whose storage is not a storage of the file")
        if type(offset) is not int or offset < 0:
            raise pickle.UnpicklingError(f"a tensor's offset {offset!r}: expected an integer >= 0")
        shape, steps = _ints(size, "size"), _ints(stride, "stride")
        if len(shape) != len(steps):
            raise pickle.UnpicklingError(f"a tensor of size {shape} with strides {steps}")
        numel = math.prod(shape)
        if numel > storage.size:
            raise pickle.UnpicklingError(
                f"a tensor of {numel} elements on a storage of {storage.size}"
            )
        if numel > 0:
            end = offset + sum((n - 1) * st for n, st in zip(shape, steps, strict=True)) + 1
            if end > storage.size:
                raise pickle.UnpicklingError("a tensor reaches beyond its storage")
        self._rebuilt_b += numel * storage.itemsize
        if self._rebuilt_b > REBUILT_PER_FILE_B * self._archive.size_b:
            raise pickle.UnpicklingError("the tensors built exceed the file's size many times")
        if numel == 0:
            return np.zeros(shape, dtype=storage.dtype)
        # numpy checks the extent against the buffer once more (it raises, never reads past).
        view = np.ndarray(
            shape,
            dtype=storage.dtype,
            buffer=storage,
            offset=offset * storage.itemsize,
            strides=tuple(st * storage.itemsize for st in steps),
        )
        return np.array(view)


class _Archive:
    """The zip archive's entries under its one folder, each read once and size-checked."""

    def __init__(self, zipped: zipfile.ZipFile, prefix: str, size_b: int) -> None:
        self._zip, self._prefix, self.size_b = zipped, prefix, size_b
        self._read_b = 0
        order = f"{prefix}/byteorder"
        names = set(zipped.namelist())
        self.little = self.read("byteorder").decode().strip() != "big" if order in names else True

    def read(self, name: str) -> bytes:
        try:
            info = self._zip.getinfo(f"{self._prefix}/{name}")
        except KeyError:
            raise pickle.UnpicklingError(f"no entry {name!r} in the archive") from None
        # Both sizes: zipfile asks the file for compress_size bytes at once (one allocation).
        declared = max(info.file_size, info.compress_size)
        self._read_b += declared
        if declared > self.size_b or self._read_b > self.size_b:
            raise pickle.UnpicklingError(
                f"entry {name!r} declares {declared} bytes in a {self.size_b}-byte file"
            )
        return self._zip.read(info)


def read_state_file(path: Path) -> Any:
    """The object a ``torch.save`` zip file holds, tensors as numpy arrays."""
    size_b = Path(path).stat().st_size
    if size_b > MAX_FILE_B:
        raise pickle.UnpicklingError(f"{size_b} bytes: larger than a model file ({MAX_FILE_B})")
    if not zipfile.is_zipfile(path):
        raise UnsupportedStateFile("not a zip archive (an old torch format)")
    with zipfile.ZipFile(path) as zipped:
        pickles = [n for n in zipped.namelist() if n.endswith("/data.pkl")]
        if len(pickles) != 1:
            raise pickle.UnpicklingError("no single data.pkl in the archive")
        archive = _Archive(zipped, pickles[0][: -len("/data.pkl")], size_b)
        data = archive.read("data.pkl")
        _scan(data)
        return _StateUnpickler(data, archive).load()


def as_array(value: Any) -> np.ndarray:
    """``value`` (an array from :func:`read_state_file`, or a tensor from ``torch.load``) as
    a numpy array."""
    if isinstance(value, np.ndarray):
        return value
    return np.asarray(value.detach().cpu().numpy())  # a tensor from torch.load
