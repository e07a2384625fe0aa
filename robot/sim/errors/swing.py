"""The hanging part of the cable and hose swings when the arm accelerates.

Physical reason: between its last clamp on the forearm and the tool, the gripper's cable
(and any air or vacuum hose) hangs in a loop. Accelerating the flange sideways sets that
loop swinging like a pendulum of a few tenths of a metre (about 0.5-2 Hz), lightly damped
by air and the cable's own stiffness, and the swinging loop tugs at the tool. At a steady
acceleration ``a`` it trails and pulls back with about its own mass times ``a``; near its
frequency the tug builds up by the resonance. Unlike the pose-dependent cable wrench
(:mod:`robot.sim.errors.cable`) it follows the motion's history, not the pose, and it is what
leaves the moving arm's compensated force with a slow residual in the 0.2-2.5 Hz band.

Model, per horizontal axis of the base frame:
``y'' + 2 zeta w y' + w^2 y = -m w^2 a_h`` with ``a_h`` the flange's horizontal
acceleration and ``m`` the swinging mass [kg = N per m/s^2]; the tug ``y`` [N] is turned
into the sensor frame. Default: 0.5-2 Hz, damping ratio 0.05-0.3, 0.05-0.3 kg. The input is
held over each period (exact zero-order-hold discretisation). Once the tug has died down below
0.1 mN (a thousandth of the sensor's noise) with the flange not accelerating, the loop is let
hang still and nothing is computed until the arm accelerates again.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from robot.sim.errors.ranges import ErrorRanges

#: Below this tug [N] (and its rate over the mode's frequency) the loop hangs still.
_QUIET_N = 1e-4
#: Below this acceleration [m/s^2] the flange does not accelerate (a still arm's rounding).
_STILL_M_S2 = 1e-9


class HoseSwing:
    """The swinging loop of ``frequency_hz``, ``damping_ratio`` and ``mass_kg``; :meth:`step`
    once per sample with the flange's acceleration (base frame)."""

    def __init__(
        self, frequency_hz: float, damping_ratio: float, mass_kg: float, period_s: float
    ) -> None:
        self.frequency_hz = float(frequency_hz)
        self.damping_ratio = float(damping_ratio)
        self.mass_kg = float(mass_kg)
        w = 2.0 * math.pi * self.frequency_hz
        a = np.zeros((3, 3))
        a[0, 1] = 1.0
        a[1, :] = [-w * w, -2.0 * self.damping_ratio * w, -self.mass_kg * w * w]
        m = expm(a * period_s)  # [y, y', input] over one period, the input held
        self._step = tuple(float(v) for v in m[:2, :].ravel())
        self._state = [0.0, 0.0, 0.0, 0.0]  # y_x, y'_x, y_y, y'_y (base frame) [N, N/s]
        self._quiet = True
        self._rate_scale = w

    @classmethod
    def draw(cls, ranges: ErrorRanges, rng: np.random.Generator, period_s: float) -> HoseSwing:
        """Frequency, damping ratio and mass uniformly within ``ranges`` (3 numbers)."""
        u = rng.random(3)
        (f0, f1), (z0, z1), (m0, m1) = ranges.swing_hz, ranges.swing_damping, ranges.swing_kg
        return cls(
            f0 + (f1 - f0) * float(u[0]),
            z0 + (z1 - z0) * float(u[1]),
            m0 + (m1 - m0) * float(u[2]),
            period_s,
        )

    def step(self, accel_x_m_s2: float, accel_y_m_s2: float) -> tuple[float, float] | None:
        """The tug [N] (x, y, base frame) at the end of this period for the flange's
        horizontal acceleration (base frame) [m/s^2] over it; None when the loop hangs still."""
        still = abs(accel_x_m_s2) < _STILL_M_S2 and abs(accel_y_m_s2) < _STILL_M_S2
        if self._quiet and still:
            return None
        a11, a12, b1, a21, a22, b2 = self._step
        yx, vx, yy, vy = self._state
        nyx = a11 * yx + a12 * vx + b1 * accel_x_m_s2
        nvx = a21 * yx + a22 * vx + b2 * accel_x_m_s2
        nyy = a11 * yy + a12 * vy + b1 * accel_y_m_s2
        nvy = a21 * yy + a22 * vy + b2 * accel_y_m_s2
        self._state = [nyx, nvx, nyy, nvy]
        scale = self._rate_scale
        if still and max(abs(nyx), abs(nyy), abs(nvx) / scale, abs(nvy) / scale) < _QUIET_N:
            self._quiet = True
            self._state = [0.0, 0.0, 0.0, 0.0]
            return None
        self._quiet = False
        return (nyx, nyy)
