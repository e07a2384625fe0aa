"""The simulator's parameters from ``sim_configs/`` (robot.toml, sensor.toml)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from handover.config import SIM_CONFIGS, from_mapping, load_dataclass, load_toml
from handover.errors import ConfigError
from handover.world.scenario import SensorOverrides
from robot.sim.errors import ErrorRanges
from robot.sim.params import ArmParams, GripperParams, SensorParams, SimParams


def load_sensor_section(path: Path) -> tuple[SensorParams, ErrorRanges]:
    """``[sensor]`` of ``path``: the sensor's own parameters and the error model's ranges
    (one table, each key belongs to one of them). A bad key or value raises ConfigError
    naming the file and ``sensor.<field>``."""
    data = load_toml(path).get("sensor", {})
    sensor_fields = set(SensorParams.__dataclass_fields__)
    range_fields = set(ErrorRanges.field_names())
    if isinstance(data, dict):
        unknown = sorted(set(data) - sensor_fields - range_fields)
        if unknown:
            known = ", ".join(sorted(sensor_fields | range_fields))
            raise ConfigError(
                str(path), f"sensor.{unknown[0]}", f"unknown field (expected one of: {known})"
            )
        ranges_data = {k: v for k, v in data.items() if k in range_fields}
        data = {k: v for k, v in data.items() if k in sensor_fields}
    else:
        ranges_data = {}
    sensor = from_mapping(SensorParams, data, source=str(path), prefix="sensor")
    ranges = from_mapping(ErrorRanges, ranges_data, source=str(path), prefix="sensor")
    return sensor, ranges


def load_sim_params(
    robot_toml: Path | None = None,
    sensor_toml: Path | None = None,
    overrides: SensorOverrides | None = None,
) -> SimParams:
    """SimParams from ``robot.toml`` ([arm], [gripper]) and ``sensor.toml`` ([sensor]),
    defaulting to the files in ``sim_configs/``, with a scenario's sensor ``overrides``.
    A bad file raises ConfigError naming the file and the field."""
    robot_path = robot_toml or SIM_CONFIGS / "robot.toml"
    sensor_path = sensor_toml or SIM_CONFIGS / "sensor.toml"
    sensor, ranges = load_sensor_section(sensor_path)
    if overrides is not None:
        sensor, ranges = overrides.apply(sensor, ranges)
        if overrides.noise_std_n is not None:
            sensor = replace(sensor, noise_std_n=overrides.noise_std_n)
        if overrides.drift_rate_n_per_sqrt_s is not None:
            sensor = replace(sensor, drift_n_per_sqrt_s=overrides.drift_rate_n_per_sqrt_s)
    return SimParams(
        arm=load_dataclass(ArmParams, robot_path, "arm"),
        gripper=load_dataclass(GripperParams, robot_path, "gripper"),
        sensor=sensor,
        error_ranges=ranges,
    )
