"""``handover calibrate``: identifies the simulated payload, writes TOML, refuses bad values."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from handover.cli import main


def test_calibrate_json_recovers_the_simulated_load_and_writes_toml(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "payload.toml"
    code = main(
        ["calibrate", "--payload-mass", "1.2", "--poses", "6", "--seed", "4", "--json"]
        + ["--out", str(out)]
    )
    assert code == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out)  # exactly one JSON object on stdout
    assert "pose 6/6" in captured.err  # progress goes to stderr
    # The simulated gripper is not the nominal 0.9 kg (the error model: +-5 %).
    assert abs(result["true_mass_kg"] - (0.9 + 1.2)) <= 0.05 * 0.9 + 1e-9
    # The cable's pose-dependent pull and the sensor's mounting are not in the static model:
    # they cost the fit about a percent of the mass and a few millimetres.
    assert abs(result["mass_kg"] - result["true_mass_kg"]) < 0.04
    assert len(result["com_m"]) == 3 and len(result["bias"]) == 6
    pairs = zip(result["com_m"], result["true_com_m"], strict=True)
    com_error = sum((a - b) ** 2 for a, b in pairs) ** 0.5
    assert com_error < 0.006
    # Without contact the compensated force is the noise (3 axes of 0.15 N) and those errors.
    assert result["residual_rms_n"] < 0.6
    written = tomllib.loads(out.read_text())["payload"]
    assert written["mass_kg"] == pytest.approx(result["mass_kg"])
    assert written["bias"] == pytest.approx(result["bias"])


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["--payload-mass", "-0.5"], "--payload-mass -0.5"),
        (["--payload-mass", "nan"], "--payload-mass nan"),
        (["--poses", "3"], "--poses 3"),
    ],
)
def test_bad_values_name_the_flag_and_exit_2(
    argv: list[str], flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["calibrate", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0]


def test_unwritable_out_file_is_a_user_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "missing-dir" / "payload.toml"
    assert main(["calibrate", "--poses", "4", "--out", str(out)]) == 2
    assert "--out" in capsys.readouterr().err
