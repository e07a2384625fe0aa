"""The simulator's configuration: sensor.toml's error model, a scenario's and the taker
population's overrides of it, and the errors they report."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from handover.errors import ConfigError
from handover.tune.population import load_population, sample_mapping, sample_scenario
from handover.world.scenario import load_scenario
from handover.world.sim_params import load_sim_params
from robot.sim.errors import ErrorRanges

SCENARIO = """
name = "quiet_arm"
seed = 3
time_limit_s = 10.0
expect = "kept"
[payload]
mass_kg = 0.5
[handover]
position_m = [0.45, -0.35, 0.35]
[sensor]
noise_std_n = 0.1
"""


def test_sensor_toml_sets_the_mode_and_any_range(tmp_path: Path) -> None:
    path = tmp_path / "sensor.toml"
    path.write_text('[sensor]\nerrors = "ideal"\nnoise_std_n = 0.2\nlatency_s = [0.004, 0.004]\n')
    params = load_sim_params(sensor_toml=path)
    assert params.sensor.errors == "ideal" and params.sensor.noise_std_n == 0.2
    assert params.error_ranges == replace(ErrorRanges(), latency_s=(0.004, 0.004))


@pytest.mark.parametrize(
    ("text", "field", "words"),
    [
        ('[sensor]\nerrors = "perfect"\n', "sensor.errors", "realistic"),
        ("[sensor]\nmounting_deg = [2.0, 0.5]\n", "sensor.mounting_deg", "low <= high"),
        ("[sensor]\ncable_peak_n = 0.5\n", "sensor.cable_peak_n", "array"),
        ("[sensor]\ntool_mass_error = 0.9\n", "sensor.tool_mass_error", "0.5"),
        ("[sensor]\ncable = 1.0\n", "sensor.cable", "cable_peak_n"),
    ],
)
def test_a_bad_sensor_field_names_the_file_and_the_field(
    tmp_path: Path, text: str, field: str, words: str
) -> None:
    path = tmp_path / "sensor.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_sim_params(sensor_toml=path)
    assert info.value.field == field and str(path) in str(info.value)
    assert words in info.value.reason


def test_a_scenario_overrides_the_error_model(tmp_path: Path) -> None:
    path = tmp_path / "quiet_arm.toml"
    path.write_text(SCENARIO + 'errors = "ideal"\nswing_kg = [0.0, 0.0]\n')
    scenario = load_scenario(path)
    params = load_sim_params(overrides=scenario.sensor)
    assert params.sensor.errors == "ideal" and params.sensor.noise_std_n == 0.1
    assert params.error_ranges.swing_kg == (0.0, 0.0)
    assert params.error_ranges.cable_peak_n == ErrorRanges().cable_peak_n  # sensor.toml's
    plain = tmp_path / "plain.toml"
    plain.write_text(SCENARIO)
    assert load_sim_params(overrides=load_scenario(plain).sensor).sensor.errors == "realistic"


def test_a_bad_scenario_range_names_the_file_and_the_field(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(SCENARIO + "latency_s = [0.0, 0.5]\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert info.value.field == "sensor.latency_s" and str(path) in str(info.value)


def test_the_population_passes_its_error_model_to_every_taker(tmp_path: Path) -> None:
    path = tmp_path / "takers.toml"
    path.write_text('[sensor]\nerrors = "ideal"\nmounting_deg = [1.0, 1.5]\n')
    population = load_population(path)
    shipped = load_population()
    for index in range(5):
        mapping = sample_mapping(population, index, 7)
        plain = sample_mapping(shipped, index, 7)
        assert mapping["sensor"]["errors"] == "ideal"
        assert mapping["sensor"]["mounting_deg"] == [1.0, 1.5]
        # No draw for them: everything else about the taker is the shipped population's.
        del mapping["sensor"]["errors"], mapping["sensor"]["mounting_deg"]
        assert mapping == plain
        scenario = sample_scenario(population, index, 7)
        params = load_sim_params(overrides=scenario.sensor)
        assert params.sensor.errors == "ideal" and params.error_ranges.mounting_deg == (1.0, 1.5)
    assert "errors" not in sample_mapping(shipped, 0, 7)["sensor"]  # follows sensor.toml


def test_a_bad_population_range_names_the_field(tmp_path: Path) -> None:
    path = tmp_path / "takers.toml"
    path.write_text("[sensor]\nringing_hz = [40.0, 10.0]\n")
    with pytest.raises(ConfigError) as info:
        load_population(path)
    assert info.value.field == "sensor.ringing_hz" and str(path) in str(info.value)
