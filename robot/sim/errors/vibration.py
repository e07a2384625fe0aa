"""Accelerating the arm excites its structure: lines at 15-60 Hz in the wrist reading.

Physical reason: the joint torques that accelerate the arm also excite its structural modes
(gearbox and link flexibility, the base on its table); the wrist sensor feels them as the
tool side shaking at the modes' frequencies, more the harder the arm accelerates. Default: two
lines, each at a frequency within 15-60 Hz, along a random direction of the sensor frame,
with an amplitude of 0.01-0.1 N per m/s^2 of the flange's linear acceleration (gravity
excluded) and a random phase. Forces only: the torques they add at the sensor are a
centimetre's lever of these, far below the torque noise.
"""

from __future__ import annotations

import math

import numpy as np

from robot.sim.errors.ranges import ErrorRanges

#: Structural lines per episode.
LINES = 2
#: Below this flange acceleration [m/s^2] the arm is still: no lines.
_STILL_M_S2 = 1e-9


class StructuralVibration:
    """Lines ``sum_i gain_i |a| sin(2 pi f_i t + phase_i) direction_i`` [N] (3,), sensor frame.

    ``frequencies_hz`` (n,), ``gains_n_per_m_s2`` (n,), ``directions`` (n, 3) unit vectors,
    ``phases_rad`` (n,).
    """

    def __init__(
        self,
        frequencies_hz: np.ndarray,
        gains_n_per_m_s2: np.ndarray,
        directions: np.ndarray,
        phases_rad: np.ndarray,
    ) -> None:
        self.frequencies_hz = np.array(frequencies_hz, dtype=float)
        self.gains_n_per_m_s2 = np.array(gains_n_per_m_s2, dtype=float)
        self.directions = np.array(directions, dtype=float).reshape(-1, 3)
        self.phases_rad = np.array(phases_rad, dtype=float)
        # Plain floats for the per-sample sum (a handful of numbers: numpy's per-call cost
        # would dominate).
        self._lines = [
            (2.0 * math.pi * f, g * float(d[0]), g * float(d[1]), g * float(d[2]), p)
            for f, g, d, p in zip(
                self.frequencies_hz.tolist(),
                self.gains_n_per_m_s2.tolist(),
                self.directions,
                self.phases_rad.tolist(),
                strict=True,
            )
        ]

    @classmethod
    def draw(cls, ranges: ErrorRanges, rng: np.random.Generator) -> StructuralVibration:
        """:data:`LINES` lines: frequency, gain, direction and phase of each from ``rng``."""
        f = rng.uniform(*ranges.vibration_hz, LINES)
        g = rng.uniform(*ranges.vibration_n_per_m_s2, LINES)
        d = rng.standard_normal((LINES, 3))
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        phases = rng.uniform(0.0, 2.0 * math.pi, LINES)
        return cls(f, g, d, phases)

    def force(self, accel_m_s2: float, t_s: float) -> tuple[float, float, float]:
        """The lines' force [N] (fx, fy, fz) at ``t_s`` [s] for a flange acceleration of
        ``accel_m_s2`` [m/s^2] (its norm, gravity excluded)."""
        fx = fy = fz = 0.0
        if accel_m_s2 < _STILL_M_S2:  # a still arm's acceleration is rounding (~1e-12)
            return (fx, fy, fz)
        for omega, gx, gy, gz, phase in self._lines:
            s = accel_m_s2 * math.sin(omega * t_s + phase)
            fx += gx * s
            fy += gy * s
            fz += gz * s
        return (fx, fy, fz)
