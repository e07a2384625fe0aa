"""``handover sim-check``: its JSON figures are the sensor's physics, and bad input exits 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from handover.cli import main
from handover.world.sim_params import load_sim_params
from robot.sim import SimParams

QUIET_SENSOR = """
[sensor]
errors = "ideal"
bias_std_n = 0.0
bias_std_nm = 0.0
drift_n_per_sqrt_s = 0.0
drift_nm_per_sqrt_s = 0.0
noise_std_n = 0.0
noise_std_nm = 0.0
"""


def _run_json(capsys: pytest.CaptureFixture[str], *extra: str) -> dict:
    assert main(["sim-check", "--json", "--seconds", "0.6", *extra]) == 0
    out = capsys.readouterr().out
    assert len(out.strip().splitlines()) == 1
    return json.loads(out)


def test_json_reports_noise_and_static_error_of_the_ideal_sensor(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sensor = tmp_path / "sensor.toml"
    sensor.write_text('[sensor]\nerrors = "ideal"\n')  # bias, drift and noise only
    result = _run_json(capsys, "--seed", "2", "--sensor-config", str(sensor))
    assert result["rtf"] > 0.0 and result["rtf_cpu"] > 0.0
    assert len(result["noise_std_n"]) == 3 and len(result["static_force_error_n"]) == 3
    for std in result["noise_std_n"]:
        assert std == pytest.approx(0.15, rel=0.25)  # 300 samples of 0.15 N noise
    assert max(result["static_force_error_n"]) < 0.03  # 3.5 standard errors of the mean
    assert result["load_kg"] == pytest.approx(1.9)


def test_quiet_sensor_matches_the_model_and_shows_the_servo_lag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sensor = tmp_path / "sensor.toml"
    sensor.write_text(QUIET_SENSOR)
    result = _run_json(capsys, "--sensor-config", str(sensor))
    assert max(result["static_force_error_n"]) < 1e-6
    assert max(result["noise_std_n"]) < 1e-9
    motion = result["motion"]
    assert motion["peak_inertial_force_n"] > 1.0
    # Measured joint velocities explain the reading; the commanded acceleration does not.
    assert max(motion["residual_max_n"]) < 0.05
    assert max(motion["commanded_accel_residual_max_n"]) > 0.3


def test_text_report_names_the_figures(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim-check", "--seconds", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "real-time factor" in out and "noise std" in out and "Ruckig motion" in out


def test_shipped_configuration_is_the_documented_default() -> None:
    assert load_sim_params() == SimParams()


@pytest.mark.parametrize("seconds", ["0", "-1", "nan", "abc", "1e9"])
def test_bad_seconds_exit_2(seconds: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["sim-check", "--seconds", seconds])
    assert info.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("[sensor]\nnoise_std_n = -1.0\n", "sensor.noise_std_n"),
        ("[sensor]\nnoise = 1.0\n", "sensor.noise"),
        ("[sensor\n", "(syntax)"),
    ],
)
def test_bad_sensor_file_is_one_line_and_exit_2(
    tmp_path: Path, text: str, field: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "sensor.toml"
    path.write_text(text)
    assert main(["sim-check", "--sensor-config", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0]


def test_missing_robot_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim-check", "--robot-config", str(tmp_path / "none.toml")]) == 2
    assert "no such file" in capsys.readouterr().err


def _one_part(**ranges: object) -> SimParams:
    """The realistic arm with only the given parts on, and a sensor of little noise."""
    from dataclasses import replace

    from robot.sim import SensorParams
    from robot.sim.errors import ErrorRanges

    off = ErrorRanges(
        tool_mass_error=0.0,
        tool_com_error_m=0.0,
        tool_inertia_error=0.0,
        object_size_m=(0.08, 0.08),
        mounting_deg=(0.0, 0.0),
        lowpass_hz=(1000.0, 1000.0),
        latency_s=(0.0, 0.0),
        cable_peak_n=(0.0, 0.0),
        cable_peak_nm=(0.0, 0.0),
        vibration_n_per_m_s2=(0.0, 0.0),
        ringing_gain=(0.0, 0.0),
        swing_kg=(0.0, 0.0),
    )
    sensor = SensorParams(noise_std_n=0.02, noise_std_nm=0.001)
    return SimParams(sensor=sensor, error_ranges=replace(off, **ranges))  # type: ignore[arg-type]


def test_the_learned_parts_take_their_error_out_of_the_transport() -> None:
    from handover.commands.sim_check import episode_residuals
    from robot.compensation import CompensationSettings

    def transport_offset(params: SimParams, settings: CompensationSettings) -> float:
        f = episode_residuals(params, 2, 0.2, compensation=settings)["transport"]
        return float(np.linalg.norm(f.mean(axis=0)))

    nothing = CompensationSettings(mounting_tilt=False)
    # The object's weight turned by a 2 deg mounting: a lasting offset, unless learned.
    mounted = _one_part(mounting_deg=(2.0, 2.0))
    untilted = transport_offset(mounted, nothing)
    assert untilted > 0.05  # up to 1 kg x g x sin(2 deg) = 0.34 N, by the axis's direction
    assert transport_offset(mounted, CompensationSettings()) < 0.3 * untilted
    # The cable's pull changing along the route: mapped at start-up with nothing held.
    cabled = _one_part(cable_peak_n=(1.0, 1.0), cable_peak_nm=(0.05, 0.05))
    plain = episode_residuals(cabled, 2, 0.2, compensation=nothing)["transport"]
    mapped = episode_residuals(
        cabled, 2, 0.2, compensation=CompensationSettings(mounting_tilt=False, route_map=True)
    )["transport"]
    drift = [float(np.max(np.abs(f - f[:50].mean(axis=0)))) for f in (plain, mapped)]
    assert drift[0] > 0.1 and drift[1] < 0.5 * drift[0]
