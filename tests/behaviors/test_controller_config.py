"""The controller configuration: defaults, validation and the committed TOML file."""

from __future__ import annotations

import dataclasses

import pytest

from behaviors.config import (
    AcquireCheck,
    BumpConfig,
    ControllerConfig,
    CueConfig,
    GateThresholds,
    GestureTiming,
    SafetyLimits,
    SpeedLimits,
    Timeouts,
    VerifyCheck,
)
from handover.config import SIM_CONFIGS, from_mapping, load_dataclass
from handover.errors import ConfigError
from perception.errors import ParameterError


def test_the_committed_toml_sets_every_field_to_its_documented_default() -> None:
    path = SIM_CONFIGS / "controller.toml"
    assert load_dataclass(ControllerConfig, path) == ControllerConfig()
    text = path.read_text()
    for section in dataclasses.fields(ControllerConfig):
        value = getattr(ControllerConfig(), section.name)
        if dataclasses.is_dataclass(value):
            assert f"[{section.name}]" in text
            for f in dataclasses.fields(value):
                assert f"\n{f.name} = " in text, f"{section.name}.{f.name} missing from the TOML"


def test_timing_cue_bump_and_sensor_limit_defaults() -> None:
    cfg = ControllerConfig()
    assert cfg.gestures.grace_s == 0.2
    assert cfg.timeouts.present_s == 20.0
    assert (cfg.cue.step_m, cfg.cue.max_cues) == (0.05, 3)
    assert cfg.bump.max_bumps == 3
    assert cfg.safety.frozen_cycles_max == 10
    assert (cfg.safety.sensor_force_range_n, cfg.safety.sensor_torque_range_nm) == (50.0, 10.0)


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: GateThresholds(min_load_share=0.0), "min_load_share"),
        (lambda: GateThresholds(min_load_share=1.5), "min_load_share"),
        (lambda: GateThresholds(min_pull_n=-1.0), "min_pull_n"),
        (lambda: GateThresholds(dwell_s=float("nan")), "dwell_s"),
        (lambda: GateThresholds(onset_lift_cap_n=-0.5), "onset_lift_cap_n"),
        (lambda: GateThresholds(onset_lift_cap_n=float("inf")), "onset_lift_cap_n"),
        (lambda: GateThresholds(max_carry_per_weight=0.9), "max_carry_per_weight"),
        (lambda: GateThresholds(max_carry_per_weight=float("nan")), "max_carry_per_weight"),
        (lambda: GateThresholds(max_carry_per_weight=True), "max_carry_per_weight"),
        (lambda: GestureTiming(grace_s=0.0), "grace_s"),
        (lambda: Timeouts(present_s=float("inf")), "present_s"),
        (lambda: AcquireCheck(min_mass_kg=0.0), "min_mass_kg"),
        (lambda: VerifyCheck(left_fraction=0.7, remains_fraction=0.6), "remains_fraction"),
        (lambda: BumpConfig(max_bumps=0), "max_bumps"),
        (lambda: BumpConfig(clear_force_n=9.0), "clear_force_n"),
        (lambda: CueConfig(step_m=0.5), "step_m"),
        (lambda: CueConfig(max_cues=True), "max_cues"),
        (lambda: SafetyLimits(saturation_margin=1.2), "saturation_margin"),
        (lambda: SpeedLimits(max_velocity_rad_s=4.0), "max_velocity_rad_s"),
        (lambda: ControllerConfig(person_direction_xy=(0.0, 0.0)), "person_direction_xy"),
        (lambda: ControllerConfig(bump=BumpConfig(force_n=45.0)), "bump.force_n"),
    ],
)
def test_out_of_range_values_name_the_field(build, field: str) -> None:
    with pytest.raises(ParameterError) as info:
        build()
    assert info.value.field == field
    assert isinstance(info.value, ValueError)
    assert field.split(".")[-1] in str(info.value)


def test_a_bad_file_value_reports_file_and_dotted_field(tmp_path) -> None:
    path = tmp_path / "controller.toml"
    path.write_text("[gate]\nmin_pull_n = -2.0\n")
    with pytest.raises(ConfigError) as info:
        load_dataclass(ControllerConfig, path)
    assert info.value.field == "gate.min_pull_n"
    assert str(path) in str(info.value) and "-2.0" in str(info.value)


def test_unknown_fields_are_refused() -> None:
    with pytest.raises(ConfigError, match="timeouts.present_ms"):
        from_mapping(ControllerConfig, {"timeouts": {"present_ms": 20000}}, source="x.toml")


def test_person_side_loads_from_toml() -> None:
    cfg = from_mapping(ControllerConfig, {"person_direction_xy": [0, -1]})
    assert cfg.person_direction_xy == (0.0, -1.0)
