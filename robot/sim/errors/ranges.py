"""The ranges the simulated arm's error model draws from, one per named part.

Loaded from ``sim_configs/sensor.toml`` (``[sensor]``, beside :class:`robot.sim.SensorParams`)
and overridable per scenario and per taker population. Every part of
:class:`robot.sim.errors.SensorErrorModel` draws its numbers uniformly within its range once
per episode; ``(low, high)`` tuples are closed intervals, a single ``*_error`` number is a
symmetric ``+-`` range. A range with ``low == high`` fixes the value; zero switches a part off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from robot.errors import ParameterError

Range = tuple[float, float]

#: Bounds every range must lie within: (field, lowest low, highest high, unit).
_BOUNDS: tuple[tuple[str, float, float, str], ...] = (
    ("object_size_m", 0.01, 0.5, "m"),
    ("mounting_deg", 0.0, 10.0, "deg"),
    ("lowpass_hz", 5.0, 1000.0, "Hz"),
    ("latency_s", 0.0, 0.05, "s"),
    ("cable_peak_n", 0.0, 10.0, "N"),
    ("cable_peak_nm", 0.0, 1.0, "Nm"),
    ("vibration_hz", 1.0, 240.0, "Hz"),
    ("vibration_n_per_m_s2", 0.0, 2.0, "N per m/s^2"),
    ("ringing_hz", 1.0, 240.0, "Hz"),
    ("ringing_damping", 0.01, 1.0, ""),
    ("ringing_gain", 0.0, 1.0, "N per N"),
    ("swing_hz", 0.1, 10.0, "Hz"),
    ("swing_damping", 0.01, 1.0, ""),
    ("swing_kg", 0.0, 2.0, "kg"),
)
#: Symmetric errors: (field, largest value, unit).
_SYMMETRIC: tuple[tuple[str, float, str], ...] = (
    ("tool_mass_error", 0.5, "(share of the nominal mass)"),
    ("tool_com_error_m", 0.05, "m"),
    ("tool_inertia_error", 0.9, "(share of the nominal inertia)"),
)


def check_range(name: str, value: object, low: float, high: float, unit: str) -> Range:
    """``value`` as a ``(low, high)`` range inside ``[low, high]``; ParameterError otherwise."""
    pair: list[object] = list(value) if isinstance(value, tuple | list) else []
    ok = len(pair) == 2 and all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in pair
    )
    if ok:
        a, b = float(pair[0]), float(pair[1])  # type: ignore[arg-type]
        ok = low <= a <= b <= high
    if not ok:
        expected = f"expected [low, high] with {low} <= low <= high <= {high} {unit}"
        raise ParameterError(name, value, expected.rstrip())
    return (a, b)


@dataclass(frozen=True, kw_only=True)
class ErrorRanges:
    """Per-episode ranges of the error model's parts (defaults: issue figures for a UR5e).

    The tool (a Robotiq 2F-85 on the flange) differs from the nominal figures the controller
    is given; the held object's inertia is a box of drawn sides, not the cube the
    compensation assumes; the sensor is mounted a little rotated, filters and lags; the
    cable and hose pull with a pose-dependent wrench, and their hanging loop swings when the
    arm accelerates; accelerations excite the structure's lines; the arm below the sensor
    rings after a sudden contact change.
    """

    tool_mass_error: float = 0.05  # [1] true gripper mass = nominal x (1 + u), |u| <= this
    tool_com_error_m: float = 0.005  # [m] each axis of its centre of mass off by up to this
    tool_inertia_error: float = 0.3  # [1] its inertia tensor scaled by (1 + u), |u| <= this
    object_size_m: Range = (0.04, 0.2)  # [m] each side of the held object's true box
    mounting_deg: Range = (0.5, 2.0)  # [deg] sensor frame rotated about a random axis
    lowpass_hz: Range = (50.0, 200.0)  # [Hz] cut-off of the sensor's first-order low-pass
    latency_s: Range = (0.002, 0.008)  # [s] the arm's motion to the reading
    cable_peak_n: Range = (0.2, 1.0)  # [N] peak cable force per axis over all joint angles
    cable_peak_nm: Range = (0.02, 0.1)  # [Nm] peak cable torque per axis
    vibration_hz: Range = (15.0, 60.0)  # [Hz] each of the structure's two lines
    vibration_n_per_m_s2: Range = (0.01, 0.1)  # [N per m/s^2] line amplitude per acceleration
    ringing_hz: Range = (10.0, 40.0)  # [Hz] the arm's mode below the sensor
    ringing_damping: Range = (0.05, 0.2)  # [1] its damping ratio
    ringing_gain: Range = (0.05, 0.15)  # [N per N] ring amplitude per newton of sudden change
    swing_hz: Range = (0.5, 2.0)  # [Hz] the hanging cable loop's pendulum frequency
    swing_damping: Range = (0.05, 0.3)  # [1] its damping ratio
    swing_kg: Range = (0.05, 0.3)  # [kg] its swinging mass (N of tug per m/s^2)

    def __post_init__(self) -> None:
        for name, low, high, unit in _BOUNDS:
            object.__setattr__(self, name, check_range(name, getattr(self, name), low, high, unit))
        for name, high, unit in _SYMMETRIC:
            value = getattr(self, name)
            ok = isinstance(value, int | float) and math.isfinite(value) and 0.0 <= value <= high
            if not ok:
                raise ParameterError(name, value, f"expected 0 <= value <= {high} {unit}")

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The names of every range (the ``[sensor]`` keys they are set with)."""
        return tuple(f.name for f in fields(cls))
