"""``handover classify``: events of a recording with scripted touches; errors exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from handover.cli import main
from perception.dataset import generate_recording, subject_for
from perception.gestures import LABELS, Gesture
from perception.io import write_csv
from perception.models.detector_model import default_model_path

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def touches_csv(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, tuple]:
    """A 20 s recording of a simulated person giving touches only (scripted gaps of 1-2 s)."""
    rec = generate_recording(
        subject_for(0, 3),
        np.random.default_rng(11),
        duration_s=20.0,
        weights={Gesture.TOUCH: 1.0},
        gap_s=(1.0, 2.0),
    )
    path = tmp_path_factory.mktemp("classify") / "touches.csv"
    write_csv(path, rec)
    return path, rec.events


def test_classify_finds_the_scripted_touches(
    touches_csv: tuple[Path, tuple], capsys: pytest.CaptureFixture[str]
) -> None:
    path, truth = touches_csv
    assert main(["classify", "--input", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    onsets = [e for e in out["events"] if e["kind"] == "onset"]
    assert len(truth) >= 3
    for onset_s, offset_s, gesture in truth:
        mine = [e for e in onsets if onset_s - 0.05 <= e["t"] <= offset_s]
        assert mine, f"no onset for the touch at {onset_s:.2f} s"
        assert mine[-1]["gesture"] == gesture.value  # after any revision: a touch
    # Every onset belongs to a touch; each gesture is closed by an offset.
    assert all(any(a - 0.05 <= e["t"] <= b for a, b, _ in truth) for e in onsets)
    assert sum(e["kind"] == "offset" for e in out["events"]) == len(onsets)


def test_classify_json_has_one_window_per_hop(
    touches_csv: tuple[Path, tuple], capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = touches_csv
    assert main(["classify", "--input", str(path), "--json"]) == 0
    windows = json.loads(capsys.readouterr().out)["windows"]
    t_end = np.array([w["t_end"] for w in windows])
    assert np.allclose(np.diff(t_end), 0.02)
    assert 19.9 <= t_end[-1] <= 20.0
    for w in windows[:5]:
        assert set(w["p"]) == set(LABELS) and w["label"] in LABELS
        assert abs(sum(w["p"].values()) - 1.0) < 1e-3


def test_classify_prints_events_as_text(
    touches_csv: tuple[Path, tuple], capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = touches_csv
    assert main(["classify", "--input", str(path)]) == 0
    out = capsys.readouterr().out
    assert "onset" in out and "touch" in out


def one_line_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1
    return lines[0]


def test_a_malformed_csv_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t,fx,fy,fz\n0.0,1,2,3\n0.002,1,oops,3\n")
    line = one_line_exit_2(["classify", "--input", str(bad)], capsys)
    assert "bad.csv" in line and "line 3" in line


@pytest.mark.parametrize("damage", ["truncated", "garbage"])
def test_a_corrupt_model_exits_2(
    touches_csv: tuple[Path, tuple],
    tmp_path: Path,
    damage: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    data = default_model_path().read_bytes()
    model = tmp_path / "model.pt"
    model.write_bytes(data[: len(data) // 3] if damage == "truncated" else b"\x00garbage" * 50)
    line = one_line_exit_2(
        ["classify", "--input", str(touches_csv[0]), "--model", str(model)], capsys
    )
    assert "model.pt" in line


def test_a_missing_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    one_line_exit_2(["classify", "--input", str(tmp_path / "none.csv")], capsys)


@pytest.fixture(scope="module")
def moving_arm_csvs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """One transport and retreat of the simulated arm, nobody touching, as two CSV files: with
    the motion state columns and with forces only."""
    from handover.moving_arm import record_moving_arm
    from perception.recording import UNLABELLED, Recording

    rec = record_moving_arm(3, (0.45, -0.35, 0.35))
    folder = tmp_path_factory.mktemp("moving")
    paths = []
    for name, motion in (("with_motion", rec.motion), ("forces_only", None)):
        recording = Recording(
            t_s=rec.t_s,
            wrench_sensor=rec.wrench_contact_sensor,
            labels=np.full(rec.t_s.shape[0], UNLABELLED, dtype=np.int64),
            motion=motion,
        )
        paths.append(folder / f"{name}.csv")
        write_csv(paths[-1], recording)
    return paths[0], paths[1]


def _onsets(path: Path, capsys: pytest.CaptureFixture[str]) -> list[dict]:
    assert main(["classify", "--input", str(path), "--json"]) == 0
    return [e for e in json.loads(capsys.readouterr().out)["events"] if e["kind"] == "onset"]


def test_classify_reads_the_motion_columns_and_explains_the_moving_arms_residual(
    moving_arm_csvs: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    with_motion, forces_only = moving_arm_csvs
    header = with_motion.read_text().splitlines()[0].split(",")
    assert header[7:11] == ["inertial_fx", "inertial_fy", "inertial_fz", "flange_speed"]
    assert _onsets(forces_only, capsys)  # forces alone take this residual for a contact
    assert _onsets(with_motion, capsys) == []


def test_a_recording_without_motion_columns_classifies_as_the_still_arm_detector(
    moving_arm_csvs: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    from perception.detector import GestureDetector
    from perception.io import read_csv

    rec = read_csv(moving_arm_csvs[1])
    assert rec.motion is None
    detector = GestureDetector.default()
    expected = []
    for t, w in zip(rec.t_s.tolist(), rec.wrench_sensor, strict=True):
        for e in detector.push(t, w):  # no motion state: the still arm's detector
            if e.kind == "onset":
                expected.append((round(e.t_s, 6), e.gesture.value))
    found = _onsets(moving_arm_csvs[1], capsys)
    assert [(e["t"], e["gesture"]) for e in found] == expected
