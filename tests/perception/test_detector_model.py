"""The detector's model file, its streaming windows and its (tiny) training."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from perception.errors import ModelFileError, ParameterError
from perception.gestures import LABELS, Gesture
from perception.models.detector_header import Architecture, DetectorModelHeader
from perception.models.detector_model import (
    DetectorModel,
    default_model_path,
    load_default_detector_model,
)
from perception.models.detector_training import (
    TrainingConfig,
    Windows,
    fit_detector,
    streaming_windows,
)
from perception.models.torch_state_file import read_state_file
from perception.recording import Recording, events_from_labels

torch.set_num_threads(1)

TINY = TrainingConfig(
    train_per_class=40,
    eval_per_class=10,
    epochs=2,
    batch_size=32,
    architecture=Architecture(channels=(4, 4), kernels=(5, 5), strides=(4, 4)),
)


def labelled_recording(rng: np.random.Generator, seconds: float = 12.0) -> Recording:
    """Blocks of each label; the x force equals the label index (0 out of contact)."""
    n = int(seconds * 500)
    labels = np.repeat(rng.integers(0, len(LABELS), n // 250 + 1), 250)[:n]
    labels[:400] = 0
    wrench = np.zeros((n, 6))
    wrench[:, 0] = labels
    wrench[:, :3] += rng.normal(0, 0.01, (n, 3))
    t_s = np.arange(n) / 500.0
    return Recording(t_s, wrench, labels, events_from_labels(t_s, labels))


def tiny_windows(seed: int) -> Windows:
    rng = np.random.default_rng(seed)
    recs = [labelled_recording(rng) for _ in range(2)]
    return streaming_windows(recs, 40, rng)


def test_streaming_windows_are_labelled_by_their_last_sample() -> None:
    w = tiny_windows(0)
    assert w.x.shape == (40 * len(LABELS), 300, 3)
    assert np.bincount(w.y, minlength=len(LABELS)).tolist() == [40] * len(LABELS)
    # The last sample's x force is its label; the baseline (0 N out of contact) is removed.
    assert np.allclose(w.x[:, -1, 0], w.y, atol=0.1)


def test_training_is_deterministic_for_a_seed() -> None:
    train, val = tiny_windows(1), tiny_windows(2)
    a = fit_detector(train, val, TINY)
    b = fit_detector(train, val, TINY)
    for (name, ta), tb in zip(a.net.state_dict().items(), b.net.state_dict().values(), strict=True):
        assert torch.equal(ta, tb), name
    assert a.header.accuracy["validation"] == b.header.accuracy["validation"]


def test_a_saved_and_reloaded_model_predicts_identically(tmp_path: Path) -> None:
    model = fit_detector(
        tiny_windows(3), tiny_windows(4), TINY, training_info={"data": "test blocks"}
    )
    path = tmp_path / "m.pt"
    model.save(path)
    again = DetectorModel.load(path)
    x = tiny_windows(5).x
    assert np.array_equal(model.predict_proba(x), again.predict_proba(x))
    assert again.header.to_json() == model.header.to_json()
    assert again.header.training["data"] == "test blocks"


def test_probabilities_are_a_distribution_over_the_labels() -> None:
    model = DetectorModel(DetectorModelHeader(architecture=TINY.architecture))
    p = model.predict_proba(np.random.default_rng(6).normal(size=(7, 300, 3)))
    assert p.shape == (7, len(LABELS))
    assert np.allclose(p.sum(axis=1), 1.0)


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_a_damaged_model_file_raises_model_file_error(tmp_path: Path, damage: str) -> None:
    path = tmp_path / "m.pt"
    DetectorModel(DetectorModelHeader(architecture=TINY.architecture)).save(path)
    data = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        path.write_bytes(bytes(range(256)) * 8)
    else:
        path.write_bytes(b"")
    with pytest.raises(ModelFileError, match=str(path)):
        DetectorModel.load(path)


def test_a_foreign_or_inconsistent_file_raises_model_file_error(tmp_path: Path) -> None:
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(ModelFileError, match="not a detector model"):
        DetectorModel.load(foreign)
    model = DetectorModel(DetectorModelHeader(architecture=TINY.architecture))
    # A header whose architecture does not match the weights.
    bigger = dataclasses.replace(model.header, architecture=Architecture())
    mismatched = tmp_path / "mismatch.pt"
    DetectorModel(bigger, model.net).save(mismatched)
    with pytest.raises(ModelFileError, match="corrupt"):
        DetectorModel.load(mismatched)
    with pytest.raises(ModelFileError, match="no such"):
        DetectorModel.load(tmp_path / "missing.pt")


def test_the_shipped_model_loads_with_its_provenance() -> None:
    model = load_default_detector_model()
    h = model.header
    assert h.labels == LABELS and h.window_samples == 300 and h.sample_rate_hz == 500.0
    assert h.training["data"] == "generated"
    assert set(h.training["subjects"]["test"]).isdisjoint(h.training["subjects"]["train"])
    assert 0.0 < h.accuracy["test"] <= 1.0
    assert Gesture.TAP.value in h.accuracy["test_recall"]


def test_one_window_fast_path_gives_the_network_s_probabilities() -> None:
    """predict_window (numpy) and predict_proba (torch) are one network to float32 rounding,
    over windows from noise to a 40 N push."""
    model = load_default_detector_model()
    rng = np.random.default_rng(12)
    scale = rng.uniform(0.05, 20.0, (40, 1, 1))
    x = (rng.normal(0.0, 1.0, (40, 300, 3)) * scale).astype(np.float32)
    x[:5] += np.linspace(0.0, 40.0, 300, dtype=np.float32)[:, None]
    batch = model.predict_proba(x)
    one = np.stack([model.predict_window(window) for window in x])
    assert one.shape == (40, len(LABELS)) and one.dtype == np.float64
    assert np.allclose(one, batch, rtol=0.0, atol=1e-5)
    assert np.allclose(one.sum(axis=1), 1.0, atol=1e-6)
    assert np.array_equal(one.argmax(axis=1), batch.argmax(axis=1))
    with pytest.raises(ParameterError):
        model.predict_window(x[0, :200])


def test_one_window_fast_path_sees_new_weights() -> None:
    """The numpy kernel copies the weights: after a training step or a state-dict load,
    predict_window must use the new ones, never the stale copy."""
    model = load_default_detector_model()
    window = np.random.default_rng(3).normal(0.0, 3.0, (300, 3)).astype(np.float32)
    before = model.predict_window(window)
    with torch.no_grad():
        model.net.head.bias += torch.tensor([-30.0, 0.0, 30.0, 0.0, 0.0])  # in place
    after = model.predict_window(window)
    assert not np.allclose(after, before, atol=1e-3)
    assert np.allclose(after, model.predict_proba(window[None])[0], atol=1e-5)
    model.net.load_state_dict(load_default_detector_model().net.state_dict())
    assert np.allclose(model.predict_window(window), before, atol=1e-6)


def test_the_torch_free_reader_reads_exactly_what_torch_load_reads() -> None:
    path = default_model_path()
    ours = read_state_file(path)
    theirs = torch.load(path, map_location="cpu", weights_only=True)
    assert ours["header"] == theirs["header"] and ours["format"] == theirs["format"]
    assert list(ours["state_dict"]) == list(theirs["state_dict"])
    for name, tensor in theirs["state_dict"].items():
        array = ours["state_dict"][name]
        assert array.dtype == np.float32 and array.shape == tuple(tensor.shape), name
        assert np.array_equal(array, tensor.numpy()), name


def test_a_file_holding_any_other_object_runs_no_code_and_is_refused(tmp_path: Path) -> None:
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self) -> tuple[object, tuple[str]]:
            return (os.system, (f"touch {marker}",))

    path = tmp_path / "evil.pt"
    torch.save({"format": "haptic-handover/detector-model", "version": 1, "x": Payload()}, path)
    with pytest.raises(ModelFileError, match="not a readable model file"):
        DetectorModel.load(path)
    assert not marker.exists()


def test_detecting_with_the_shipped_model_never_imports_torch() -> None:
    code = (
        "import sys, numpy as np\n"
        "from perception.detector import GestureDetector\n"
        "d = GestureDetector.default()\n"
        "w = np.random.default_rng(0).normal(0, 2, (300, 3)).astype(np.float32)\n"
        "p = d.model.predict_window(w)\n"
        "for i in range(50): d.push(i * 0.002, [0.0, 0.0, 5.0 if i > 20 else 0.0])\n"
        "assert abs(p.sum() - 1) < 1e-5\n"
        "print('torch' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_a_model_read_without_torch_predicts_as_its_torch_module() -> None:
    model = load_default_detector_model()
    window = np.random.default_rng(8).normal(0.0, 3.0, (300, 3)).astype(np.float32)
    from_arrays = model.predict_window(window)
    assert np.allclose(from_arrays, model.predict_proba(window[None])[0], atol=1e-6)
    assert np.array_equal(model.predict_window(window), from_arrays)  # now via model.net
