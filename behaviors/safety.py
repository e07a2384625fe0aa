"""Safety rules: pure checks that turn one cycle's readings into a fault reason or None.

A fault ends the episode in the chart's fault state: the arm stops and holds the object; the
gripper is never opened. The checks, in the order they are reported:

- ``non_finite``: a NaN or inf in the raw wrench, the compensated force or the mass estimate;
- ``saturated``: a raw force axis at ``saturation_margin`` of the sensor's +-50 N range, or a
  torque axis at that share of +-10 Nm (the reading no longer measures the contact);
- ``frozen``: the raw reading identical, bit for bit, for more than ``frozen_cycles_max``
  cycles (a live sensor's noise, 0.07-0.2 N per axis, never repeats exactly);
- ``force_limit``: the compensated contact force norm above ``force_limit_n``.

Late cycles are not a fault: ``overrun_cycles_max`` of them in a row stop the arm safely
(the controller's stop path, :meth:`behaviors.controller.HandoverController.request_stop`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from behaviors.config import SafetyLimits

FaultKind = Literal["non_finite", "saturated", "frozen", "force_limit"]


@dataclass(frozen=True, slots=True)
class Fault:
    """A fired safety rule: which one and a one-line explanation."""

    kind: FaultKind
    detail: str

    def __str__(self) -> str:
        return f"{self.kind}: {self.detail}"


def _values(array: np.ndarray | Sequence[float], n: int) -> list[float]:
    # Plain floats: checks of six values are faster in Python than through numpy.
    if isinstance(array, list) and len(array) == n:
        return array
    values: list[float] = np.asarray(array, dtype=float).reshape(n).tolist()
    return values


def check_finite(
    wrench_raw_sensor: np.ndarray | Sequence[float],
    force_contact_base_n: np.ndarray | Sequence[float],
    held_mass_kg: float,
) -> Fault | None:
    """Return a ``non_finite`` fault when any value is NaN or inf, else None."""
    raw = _values(wrench_raw_sensor, 6)
    if not all(map(math.isfinite, raw)):
        return Fault("non_finite", f"raw wrench {raw}")
    force = _values(force_contact_base_n, 3)
    if not all(map(math.isfinite, force)):
        return Fault("non_finite", f"contact force {force}")
    if not math.isfinite(held_mass_kg):
        return Fault("non_finite", f"held mass {held_mass_kg}")
    return None


def check_saturation(
    wrench_raw_sensor: np.ndarray | Sequence[float], limits: SafetyLimits
) -> Fault | None:
    """Return a ``saturated`` fault when a raw axis [N, Nm] reaches the margin of its range."""
    w = [abs(v) for v in _values(wrench_raw_sensor, 6)]
    force_level = limits.saturation_margin * limits.sensor_force_range_n
    torque_level = limits.saturation_margin * limits.sensor_torque_range_nm
    if max(w[:3]) >= force_level:
        return Fault("saturated", f"force {max(w[:3]):.1f} N >= {force_level:.1f} N")
    if max(w[3:]) >= torque_level:
        return Fault("saturated", f"torque {max(w[3:]):.2f} Nm >= {torque_level:.2f} Nm")
    return None


def check_force_limit(contact_force_norm_n: float, limits: SafetyLimits) -> Fault | None:
    """Return a ``force_limit`` fault when the contact force norm [N] exceeds the limit."""
    if contact_force_norm_n > limits.force_limit_n:
        return Fault(
            "force_limit", f"contact {contact_force_norm_n:.1f} N > {limits.force_limit_n:.1f} N"
        )
    return None


def frozen_count(
    previous: np.ndarray | Sequence[float] | None,
    reading: np.ndarray | Sequence[float],
    count: int,
) -> int:
    """Return how many consecutive cycles the reading has repeated (0 when it changed)."""
    if previous is not None and _values(previous, 6) == _values(reading, 6):
        return count + 1
    return 0


def check_frozen(repeats: int, limits: SafetyLimits) -> Fault | None:
    """Return a ``frozen`` fault when the reading repeated more than ``frozen_cycles_max``."""
    if repeats > limits.frozen_cycles_max:
        return Fault("frozen", f"raw reading unchanged for {repeats} cycles")
    return None


class SafetyMonitor:
    """Applies every rule each cycle, keeping what the frozen-reading rule needs."""

    __slots__ = ("limits", "_previous", "_repeats")

    def __init__(self, limits: SafetyLimits) -> None:
        self.limits = limits
        self._previous: list[float] | None = None
        self._repeats = 0

    def update(
        self,
        wrench_raw_sensor: np.ndarray | Sequence[float],
        force_contact_base_n: np.ndarray | Sequence[float],
        held_mass_kg: float,
    ) -> Fault | None:
        """Return the first fault this cycle's readings fire, or None."""
        raw = _values(wrench_raw_sensor, 6)
        force = _values(force_contact_base_n, 3)
        self._repeats = self._repeats + 1 if raw == self._previous else 0
        self._previous = raw
        limits = self.limits
        # Fast path (every cycle of a healthy sensor): all finite, far from every limit.
        if math.isfinite(sum(raw) + sum(force) + held_mass_kg):
            f_max = max(abs(raw[0]), abs(raw[1]), abs(raw[2]))
            t_max = max(abs(raw[3]), abs(raw[4]), abs(raw[5]))
            force_norm = math.hypot(force[0], force[1], force[2])
            if (
                f_max < limits.saturation_margin * limits.sensor_force_range_n
                and t_max < limits.saturation_margin * limits.sensor_torque_range_nm
                and self._repeats <= limits.frozen_cycles_max
                and force_norm <= limits.force_limit_n
            ):
                return None
        return (
            check_finite(raw, force, held_mass_kg)
            or check_saturation(raw, limits)
            or check_frozen(self._repeats, limits)
            or check_force_limit(math.hypot(*force), limits)
        )
