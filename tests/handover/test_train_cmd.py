"""``handover train`` on a folder of labelled CSV recordings; its errors exit 2."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from handover.cli import main
from perception.dataset import generate_recording, subject_for
from perception.io import write_csv
from perception.models.detector_model import DetectorModel

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def csv_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Five labelled 20 s CSV recordings, one per (simulated) person, no manifest."""
    folder = tmp_path_factory.mktemp("mine")
    for i in range(5):
        rec = generate_recording(subject_for(5, i), np.random.default_rng([5, i]), 20.0)
        write_csv(folder / f"take{i}.csv", rec)
    return folder


def test_train_on_labelled_csvs_writes_a_loadable_model(
    csv_folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "mine.pt"
    argv = ["train", "--data", str(csv_folder), "--out", str(out), "--epochs", "1"]
    assert main([*argv, "--windows", "30"]) == 0
    captured = capsys.readouterr()
    assert "epoch 1/1" in captured.err  # progress on stderr
    model = DetectorModel.load(out)
    assert model.header.training["files"] == [f"take{i}" for i in range(5)]
    assert len(model.header.training["subjects"]["test"]) == 1
    assert out.with_suffix(".json").read_text().strip() == model.header.to_json()
    assert f"{model.header.accuracy['test']:.3f}" in captured.out


def one_line_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """The command exits 2 with one error line on stderr (after any progress lines)."""
    assert main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in lines if line.startswith("handover train: error:")]
    assert len(errors) == 1 and errors[0] == lines[-1]
    return errors[0]


def test_train_errors_exit_2(
    csv_folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert "no .csv" in one_line_exit_2(["train", "--data", str(tmp_path)], capsys)
    line = one_line_exit_2(["train", "--data", str(csv_folder), "--out", "m.onnx"], capsys)
    assert ".pt" in line
    unlabelled = tmp_path / "raw"
    unlabelled.mkdir()
    for i in range(3):
        (unlabelled / f"r{i}.csv").write_text("t,fx,fy,fz\n0,0,0,0\n0.002,0,0,0\n0.004,0,0,0\n")
    line = one_line_exit_2(["train", "--data", str(unlabelled), "--windows", "10"], capsys)
    assert "label" in line


def test_train_adds_moving_arm_recordings_to_the_training_split_only(
    csv_folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "moving.pt"
    argv = ["train", "--data", str(csv_folder), "--out", str(out), "--epochs", "1"]
    assert main([*argv, "--windows", "30", "--moving-arm", "2"]) == 0
    assert "recording 2 transports" in capsys.readouterr().err
    model = DetectorModel.load(out)
    assert model.header.training["extra_train"]["moving_arm"] == 2
    subjects = model.header.training["subjects"]
    assert {50_000, 50_001} <= set(subjects["train"])
    assert not {50_000, 50_001} & set(subjects["val"] + subjects["test"])
    assert model.header.input_channels == 3  # what the network reads: force only
