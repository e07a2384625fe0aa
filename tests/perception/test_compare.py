"""The comparison trains and scores all 11 models; `handover compare` writes its report.

Budgets are injected so that the same code paths run in seconds on a tiny dataset.
"""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from handover.cli import main
from perception.compare import ComparisonBudget, compare_models
from perception.dataset import generate_recording, make_splits, subject_for
from perception.errors import ParameterError
from perception.gestures import LABELS
from perception.io import write_csv
from perception.models.classic import ClassicBudget
from perception.models.cnn import CnnConfig, SearchBudget
from perception.models.comparison_training import TrainBudget
from perception.models.model_file import load_model

torch.set_num_threads(1)

TINY = ComparisonBudget(
    autoencoder=TrainBudget(max_epochs=1, patience=1, batch_size=32),
    autoencoder_windows=60,
    autoencoder_filters=4,
    autoencoder_learning_rate=1e-3,
    cnn=SearchBudget(
        round_one=TrainBudget(1, 1, 32),
        round_two=TrainBudget(1, 1, 32),
        n_round_two=1,
        candidates=(
            CnnConfig(filters=4, dropout=(0.1, 0.1), learning_rate=1e-3),
            CnnConfig(filters=4, dropout=(0.1,), learning_rate=1e-3),
        ),
    ),
    cnn_windows=80,
    classic=ClassicBudget(
        tree_grid={"max_depth": (3, None)},
        svm_grid=({"kernel": ("linear",), "C": (1.0,)},),
        svm_search_windows=60,
    ),
    n_components=5,
)

ENTRIES = {
    "manual": {"tree", "svm"},
    "pca": {"tree", "svm"},
    "ica": {"tree", "svm"},
    "ae60": {"tree", "svm"},
    "ae100": {"tree", "svm"},
    "raw": {"cnn"},
}


@pytest.fixture(scope="module")
def tiny_splits():  # type: ignore[no-untyped-def]
    return make_splits(
        n_subjects=6, minutes_per_subject=0.4, test_subjects=2, val_subjects=2, min_test_windows=0
    )


def test_all_eleven_models_are_scored(tiny_splits) -> None:  # type: ignore[no-untyped-def]
    result = compare_models(tiny_splits.train, tiny_splits.val, tiny_splits.test, TINY, seed=1)
    out = result.to_json()
    assert {f: set(a) for f, a in out["accuracy"].items()} == ENTRIES
    assert len(out["confusion"]) == 11 and out["labels"] == list(LABELS)
    n_test = len(tiny_splits.test)
    assert out["n_test"] == n_test
    for key, matrix in out["confusion"].items():
        m = np.asarray(matrix)
        feature, algo = key.split("/")
        assert m.shape == (5, 5) and m.sum() == n_test
        assert out["accuracy"][feature][algo] == pytest.approx(np.trace(m) / n_test)
    # The reported accuracy is what the kept models predict on the test windows.
    pred = result.predict(out["best"]["svm"], tiny_splits.test.x)
    feature = out["best"]["svm"].split("/")[0]
    assert np.mean(pred == tiny_splits.test.y) == pytest.approx(out["accuracy"][feature]["svm"])
    assert 0.0 < out["pca_variance_kept"] <= 1.0 and set(out["ae_r2"]) == {"ae60", "ae100"}
    json.dumps(out)  # plain JSON types only


def test_unlabelled_or_empty_windows_are_rejected(tiny_splits) -> None:  # type: ignore[no-untyped-def]
    empty = tiny_splits.val.select(np.zeros(len(tiny_splits.val), dtype=bool))
    with pytest.raises(ParameterError):
        compare_models(tiny_splits.train, empty, tiny_splits.test, TINY)


def _write_dataset(folder: Path, n_subjects: int) -> None:
    folder.mkdir()
    for i in range(n_subjects):
        rng = np.random.default_rng([7, i])
        recording = generate_recording(subject_for(7, i), rng, duration_s=24.0)
        write_csv(folder / f"s{i}.csv", recording)


def test_compare_command_writes_report_and_json(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(ComparisonBudget, "quick", classmethod(lambda cls: TINY))
    data = tmp_path / "data"
    _write_dataset(data, 6)
    out = tmp_path / "out"
    code = main(["compare", "--data", str(data), "--quick", "--json", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0
    result = json.loads(captured.out)
    assert {f: set(a) for f, a in result["accuracy"].items()} == ENTRIES
    assert "raw/cnn" in result["confusion"] and result["n_test"] > 0
    assert "raw/cnn" in captured.err  # progress on stderr
    for name in ("comparison.md", "comparison.json", "confusion.png", "accuracy.png", "cnn.pt"):
        assert (out / name).stat().st_size > 0
    assert "| Autoencoder 100 |" in (out / "comparison.md").read_text()
    model, header = load_model(out / "cnn.pt")
    assert header.info["test_accuracy"] == result["accuracy"]["raw"]["cnn"]


def test_compare_command_needs_three_subjects(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = tmp_path / "data"
    _write_dataset(data, 2)
    assert main(["compare", "--data", str(data), "--quick", "--out", str(tmp_path / "o")]) == 2
    assert "at least 3" in capsys.readouterr().err


def test_compare_command_rejects_too_few_generated_subjects(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["compare", "--subjects", "2", "--quick", "--out", str(tmp_path / "o")]) == 2
    assert "--subjects 2" in capsys.readouterr().err
