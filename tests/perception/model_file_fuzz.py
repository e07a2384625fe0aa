"""Fuzzing the detector's model-file reader: random and mutated files, each read as the
detector reads one (``read_state_file``, then the model's checks), in this process.

Run as ``python model_file_fuzz.py CASES SEED``: prints one JSON object with the number of
cases, how each ended (``ok``,
``refused``: any exception, which ``DetectorModel.load`` turns into one ModelFileError; a
file naming torch's other storages or rebuilds among them), the largest allocation per case as a
multiple of the file's size (``tracemalloc``'s peak) and the process's peak resident memory.
A MemoryError or RecursionError, or a crash, ends the run with a non-zero exit: the test
that runs it (``test_model_file_fuzz.py``) runs it in a child process, so that a crash is a
failure, not the end of the test session.
"""

from __future__ import annotations

import json
import os
import random
import resource
import sys
import tempfile
import time
import tracemalloc
import zipfile
from io import BytesIO
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from state_file_craft import TensorSpec, archive_bytes, pickle_bytes  # noqa: E402

from perception.models.detector_model import DetectorModel, default_model_path  # noqa: E402
from perception.models.torch_state_file import read_state_file  # noqa: E402

#: Files below this size [bytes] are measured by their allocation alone (the zip reader's and
#: numpy's fixed costs, tens of KB, dwarf a tiny file's size).
SMALL_B = 32 * 1024
#: Values a crafted size, stride, offset or element count takes (besides small ones).
_NASTY = (0, 1, -1, -100_000, 2**31 - 1, 2**31, 2**62, -(2**62), 10**6, 3)


def _shipped() -> tuple[bytes, bytes, dict[str, bytes], str]:
    """The shipped model file: its bytes, its pickle, its storages' bytes, its folder."""
    raw = default_model_path().read_bytes()
    with zipfile.ZipFile(BytesIO(raw)) as archive:
        pkl = next(n for n in archive.namelist() if n.endswith("/data.pkl"))
        prefix = pkl[: -len("/data.pkl")]
        storages = {
            n[len(prefix) + len("/data/") :]: archive.read(n)
            for n in archive.namelist()
            if n.startswith(f"{prefix}/data/")
        }
        return raw, archive.read(pkl), storages, prefix


def _rezip(pkl: bytes, storages: dict[str, bytes], prefix: str) -> bytes:
    out = BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as archive:
        archive.writestr(f"{prefix}/data.pkl", pkl)
        archive.writestr(f"{prefix}/byteorder", "little")
        for key, data in storages.items():
            archive.writestr(f"{prefix}/data/{key}", data)
    return out.getvalue()


def _mutate(data: bytes, rng: random.Random) -> bytes:
    b = bytearray(data)
    for _ in range(rng.choice((1, 1, 2, 4, 8, 32))):
        kind = rng.random()
        pos = rng.randrange(len(b)) if b else 0
        if kind < 0.5 and b:
            b[pos] = rng.randrange(256)
        elif kind < 0.7:
            b[pos:pos] = rng.randbytes(rng.randrange(1, 9))
        elif kind < 0.85 and b:
            del b[pos : pos + rng.randrange(1, 9)]
        elif b:  # a 4-byte little-endian integer somewhere: a length, an index, a count
            b[pos : pos + 4] = rng.choice(_NASTY[:9]).to_bytes(8, "little", signed=True)[:4]
    return bytes(b)


def _crafted(rng: random.Random) -> bytes:
    """A model file whose tensors have random sizes, strides, offsets and element counts."""
    n = rng.choice((0, 1, 7, 100, 3000))
    storages = {"0": np.zeros(n, dtype=np.float32), "1": np.ones(rng.choice((1, 50)), np.float64)}

    def dim() -> int:
        return rng.choice(_NASTY) if rng.random() < 0.3 else rng.randrange(0, 60)

    tensors = {}
    for i in range(rng.randrange(1, 4)):
        ndim = rng.choice((0, 1, 2, 3, 9))
        tensors[f"t{i}"] = TensorSpec(
            key=rng.choice(("0", "1", "missing")),
            size=tuple(dim() for _ in range(ndim)),
            stride=tuple(dim() for _ in range(ndim)),
            offset=dim(),
            numel=rng.choice((None, None, dim())),
            storage_class=rng.choice(("FloatStorage", "DoubleStorage", "FloatStorage")),
        )
    payload = {"format": "haptic-handover/detector-model", "version": 1, "header": "{}"}
    payload["state_dict"] = tensors  # type: ignore[assignment]
    try:
        pkl = pickle_bytes(payload, storages)
    except KeyError:  # a tensor on a storage the file does not hold: name its count
        storages["missing"] = np.zeros(0, np.float32)
        pkl = pickle_bytes(payload, storages)
        del storages["missing"]
    if rng.random() < 0.3:
        pkl = _mutate(pkl, rng)
    return archive_bytes(pkl, storages)


def _case(rng: random.Random, shipped: tuple[bytes, bytes, dict[str, bytes], str]) -> bytes:
    raw, pkl, storages, prefix = shipped
    kind = rng.random()
    if kind < 0.15:
        return _mutate(raw, rng)  # mostly refused by the zip's CRCs
    if kind < 0.55:
        return _rezip(_mutate(pkl, rng), storages, prefix)
    if kind < 0.85:
        return _crafted(rng)
    if kind < 0.95:
        return raw[: rng.randrange(len(raw))]
    return rng.randbytes(rng.randrange(1, 4096))


def _peak_rss_kb() -> float:
    """This process's peak resident memory [KiB]: Linux's VmHWM (getrusage's maxrss would
    count the memory of the process it was forked from, before the exec)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1])
    except OSError:
        pass
    return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def main(cases: int, seed: int) -> dict[str, object]:
    rng = random.Random(seed)
    shipped = _shipped()
    counts = {"ok": 0, "refused": 0}
    worst = 0.0  # the largest allocation per byte of a file of at least SMALL_B
    worst_small = 0  # the largest allocation for a smaller file [bytes]
    start = time.perf_counter()
    shm = Path("/dev/shm")
    fd, name = tempfile.mkstemp(suffix=".pt", dir=shm if shm.is_dir() else None)
    os.close(fd)
    path = Path(name)
    tracemalloc.start()
    try:
        for _ in range(cases):
            data = _case(rng, shipped)
            path.write_bytes(data)
            tracemalloc.reset_peak()
            base, _ = tracemalloc.get_traced_memory()
            try:
                DetectorModel.from_payload(path, read_state_file(path))
                counts["ok"] += 1
            except (MemoryError, RecursionError):
                raise
            except Exception:  # DetectorModel.load turns each into one ModelFileError
                counts["refused"] += 1
            _, peak = tracemalloc.get_traced_memory()
            if len(data) >= SMALL_B:
                worst = max(worst, (peak - base) / len(data))
            else:
                worst_small = max(worst_small, peak - base)
    finally:
        tracemalloc.stop()
        path.unlink()
    return {
        "cases": cases,
        **counts,
        "worst_allocation_per_file_byte": round(worst, 2),
        "worst_allocation_small_file_b": worst_small,
        "max_rss_mb": round(_peak_rss_kb() / 1024, 1),
        "seconds": round(time.perf_counter() - start, 2),
    }


if __name__ == "__main__":
    print(json.dumps(main(int(sys.argv[1]), int(sys.argv[2]))))
