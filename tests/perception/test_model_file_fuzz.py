"""Model files that cannot hurt: crafted tensors and archives are refused with a reason, and
thousands of random and mutated files neither crash the process nor allocate more than a
small multiple of their size."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from perception.errors import ModelFileError
from perception.models.detector_model import DetectorModel
from perception.models.torch_state_file import read_state_file

sys.path.insert(0, str(Path(__file__).resolve().parent))

from state_file_craft import TensorSpec, archive_bytes, pickle_bytes, state_file_bytes  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def _model_file(tensors: dict[str, TensorSpec], storages: dict[str, np.ndarray]) -> bytes:
    payload = {"format": "haptic-handover/detector-model", "version": 1, "header": "{}"}
    return state_file_bytes({**payload, "state_dict": tensors}, storages)  # type: ignore[dict-item]


def test_a_crafted_file_is_what_torch_itself_reads(tmp_path: Path) -> None:
    torch = pytest.importorskip("torch")
    storages = {"0": np.arange(12, dtype=np.float32), "1": np.arange(3, dtype=np.float64)}
    tensors = {
        "a": TensorSpec("0", (3, 4), (4, 1)),
        "b": TensorSpec("0", (2, 2), (1, 4), offset=1),
        "c": TensorSpec("1", (3,), (1,), storage_class="DoubleStorage"),
        "empty": TensorSpec("0", (0, 5), (5, 1)),
    }
    path = tmp_path / "crafted.pt"
    path.write_bytes(_model_file(tensors, storages))
    theirs = torch.load(path, weights_only=True)["state_dict"]
    ours = read_state_file(path)["state_dict"]
    for name in tensors:
        assert np.array_equal(theirs[name].numpy(), ours[name]), name


_STORAGE = {"0": np.zeros(30_000, dtype=np.float32)}  # 120 KB, as the shipped model


def _bomb_zip() -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("model/data.pkl", b"\x80\x02" + b"N" * 50_000_000 + b".")
        archive.writestr("model/byteorder", "little")
    return out.getvalue()


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (  # read before the storage: a negative stride crashed the process (SIGSEGV)
            _model_file({"w": TensorSpec("0", (1000, 1000), (-100_000, 1), 29_999)}, _STORAGE),
            "stride .* expected integers >= 0",
        ),
        (  # a stride of 0: a 120 KB file asked for 784 MB
            _model_file({"w": TensorSpec("0", (14_000, 14_000), (0, 0))}, _STORAGE),
            "196000000 elements on a storage of 30000",
        ),
        (
            _model_file({"w": TensorSpec("0", (10,), (1,), offset=29_995)}, _STORAGE),
            "beyond its storage",
        ),
        (_model_file({"w": TensorSpec("0", (10,), (1,), offset=-1)}, _STORAGE), "offset -1"),
        (_model_file({"w": TensorSpec("0", (2, 2), (1,))}, _STORAGE), "with strides"),
        (_model_file({"w": TensorSpec("0", (1,) * 9, (1,) * 9)}, _STORAGE), "<= 8 ints"),
        (
            _model_file({"w": TensorSpec("0", (10,), (1,), numel=2**40)}, _STORAGE),
            "bytes for 1099511627776 elements",
        ),
        (_bomb_zip(), "declares 50000003 bytes"),
        (  # a byte string declaring 2 GB: the unpickler would allocate it before reading
            archive_bytes(b"\x80\x02B\xff\xff\xff\x7f" + b"\0" * 100 + b".", {}),
            "malformed pickle",
        ),
        (archive_bytes(b"\x80\x02Nr\xff\xff\xff\x7f.", {}), "memo index 2147483647"),
        (archive_bytes(b"\x80\x02cos\nsystem\n.", {}), "names os.system: not a state file"),
        (  # another of torch's storages: refused, never handed to torch.load unchecked
            _model_file(
                {"w": TensorSpec("0", (4, 4), (4, -1), 3, storage_class="HalfStorage")},
                {"0": np.zeros(16, dtype=np.float16)},
            ),
            r"\(torch.HalfStorage: only float32",
        ),
        (
            archive_bytes(pickle_bytes({"a": 1}, {}).replace(b"}", b"(d", 1), {}),
            "opcode DICT",
        ),
    ],
    ids=[
        "negative-stride",
        "zero-stride",
        "past-the-end",
        "negative-offset",
        "stride-rank",
        "too-many-dims",
        "storage-count",
        "deflate-bomb",
        "binbytes-2GB",
        "memo-index",
        "code",
        "half-storage",
        "text-opcode",
    ],
)
def test_a_crafted_model_file_is_refused_with_its_reason(
    tmp_path: Path, data: bytes, reason: str
) -> None:
    path = tmp_path / "bad.pt"
    path.write_bytes(data)
    assert os.path.getsize(path) < 200_000
    with pytest.raises(ModelFileError, match=reason):
        DetectorModel.load(path)


def test_random_and_mutated_model_files_neither_crash_nor_allocate_much() -> None:
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    )
    done = subprocess.run(
        [sys.executable, str(HERE / "model_file_fuzz.py"), "2000", "7"],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]  # a crash would be -11 (SIGSEGV)
    figures = json.loads(done.stdout)
    assert figures["ok"] + figures["refused"] == 2000
    assert figures["ok"] > 0 and figures["refused"] > 1000  # the mutations reach the checks
    # The storages once, the tensors built (at most twice the file), the model's own copy.
    assert figures["worst_allocation_per_file_byte"] <= 4.0
    assert figures["worst_allocation_small_file_b"] <= 256 * 1024
    assert figures["max_rss_mb"] < 300
