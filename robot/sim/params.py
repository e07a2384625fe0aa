"""Parameters of the simulated UR5e: arm servo, wrist sensor errors, gripper timing.

Frozen dataclasses validated in ``__post_init__`` (raising :class:`robot.errors.ParameterError`);
the application loads them from ``sim_configs/robot.toml`` (``[arm]``, ``[gripper]``) and
``sim_configs/sensor.toml`` (``[sensor]``: :class:`SensorParams` and the error model's
:class:`~robot.sim.errors.ErrorRanges`). No seed lives here: randomness comes from the
``numpy.random.Generator`` handed to :class:`robot.sim.SimUR5e`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Literal, get_args

from robot.errors import ParameterError
from robot.sim.errors.ranges import ErrorRanges

ErrorsMode = Literal["realistic", "ideal"]
#: ``realistic``: the error model's parts drawn per episode; ``ideal``: bias, drift and noise
#: only, on the nominal tool and object.
ERRORS_MODES: tuple[str, ...] = get_args(ErrorsMode)


def _check(obj: object, name: str, low: float, high: float, *, low_open: bool = False) -> None:
    value = getattr(obj, name)
    ok = isinstance(value, int | float) and math.isfinite(value)
    if ok:
        ok = (value > low if low_open else value >= low) and value <= high
    if not ok:
        bracket = "(" if low_open else "["
        raise ParameterError(name, value, f"must be within {bracket}{low}, {high}]")


@dataclass(frozen=True, kw_only=True)
class ArmParams:
    """Joint servo of the simulated arm.

    The commanded joint target passes through a critically damped second-order filter whose
    ramp lag is ``lag_s`` (UR's servoJ with lookahead 0.03 s lags about 34 ms); a
    computed-torque servo of bandwidth ``servo_bandwidth_hz`` then makes Pinocchio's forward
    dynamics follow the filtered reference. The linear part is integrated exactly, so any
    gain is stable at 2 ms; ``substeps`` > 1 only refines how a contact wrench couples in.
    """

    period_s: float = 0.002  # [s] control period (UR e-Series: 500 Hz)
    substeps: int = 1  # [-] integration sub-steps per period
    lag_s: float = 0.034  # [s] ramp-following lag of the servo reference
    servo_bandwidth_hz: float = 40.0  # [Hz] natural frequency of the tracking servo
    servo_damping_ratio: float = 1.0  # [-]

    def __post_init__(self) -> None:
        _check(self, "period_s", 1e-4, 0.1)
        if not isinstance(self.substeps, int) or not 1 <= self.substeps <= 50:
            raise ParameterError("substeps", self.substeps, "must be an integer in [1, 50]")
        _check(self, "lag_s", 0.0, 1.0, low_open=True)
        _check(self, "servo_bandwidth_hz", 0.1, 100.0)
        _check(self, "servo_damping_ratio", 0.3, 3.0)


@dataclass(frozen=True, kw_only=True)
class SensorParams:
    """Errors of the wrist force-torque sensor (the UR's built-in one at the flange).

    ``errors``: ``"realistic"`` (the default) adds the error model of :mod:`robot.sim.errors`
    (the tool and object differ from their nominal figures, the sensor is mounted rotated,
    filters and lags, the cable pulls, the structure vibrates and rings), each part drawn per
    episode within :class:`~robot.sim.errors.ErrorRanges`; ``"ideal"`` is the rigid-body
    wrench of the nominal bodies plus the bias, drift and noise below, nothing else.
    """

    errors: ErrorsMode = "realistic"
    bias_std_n: float = 2.0  # [N] per force axis, drawn once per episode
    bias_std_nm: float = 0.1  # [Nm] per torque axis, drawn once per episode
    drift_n_per_sqrt_s: float = 0.01  # [N/sqrt(s)] random-walk intensity, force axes
    drift_nm_per_sqrt_s: float = 0.0005  # [Nm/sqrt(s)] random-walk intensity, torque axes
    noise_std_n: float = 0.15  # [N] white noise per force axis, per sample
    noise_std_nm: float = 0.005  # [Nm] white noise per torque axis, per sample
    force_limit_n: float = 50.0  # [N] saturation, each force axis
    torque_limit_nm: float = 10.0  # [Nm] saturation, each torque axis

    def __post_init__(self) -> None:
        if self.errors not in ERRORS_MODES:
            raise ParameterError("errors", self.errors, f"expected one of {ERRORS_MODES}")
        _check(self, "bias_std_n", 0.0, 20.0)
        _check(self, "bias_std_nm", 0.0, 2.0)
        _check(self, "drift_n_per_sqrt_s", 0.0, 5.0)
        _check(self, "drift_nm_per_sqrt_s", 0.0, 0.5)
        _check(self, "noise_std_n", 0.0, 10.0)
        _check(self, "noise_std_nm", 0.0, 1.0)
        _check(self, "force_limit_n", 1.0, 1e4)
        _check(self, "torque_limit_nm", 0.1, 1e3)


@dataclass(frozen=True, kw_only=True)
class GripperParams:
    """Actuation delay of the gripper: each command takes a delay drawn uniformly from
    [``delay_min_s``, ``delay_max_s``] before the fingers are closed (object attached) or
    open (object released)."""

    delay_min_s: float = 0.15  # [s]
    delay_max_s: float = 0.30  # [s]

    def __post_init__(self) -> None:
        _check(self, "delay_min_s", 0.0, 5.0)
        _check(self, "delay_max_s", 0.0, 5.0)
        if self.delay_max_s < self.delay_min_s:
            raise ParameterError("delay_max_s", self.delay_max_s, "must be >= delay_min_s")


@dataclass(frozen=True, kw_only=True)
class SimParams:
    """Everything the simulated UR5e needs besides the payload, the rng and q0.

    ``error_ranges`` is used only with ``sensor.errors == "realistic"``.
    """

    arm: ArmParams = field(default_factory=ArmParams)
    sensor: SensorParams = field(default_factory=SensorParams)
    gripper: GripperParams = field(default_factory=GripperParams)
    error_ranges: ErrorRanges = field(default_factory=ErrorRanges)

    def __post_init__(self) -> None:
        classes = (ArmParams, SensorParams, GripperParams, ErrorRanges)
        for f, cls in zip(fields(self), classes, strict=True):
            if not isinstance(getattr(self, f.name), cls):
                raise ParameterError(f.name, getattr(self, f.name), f"must be a {cls.__name__}")
