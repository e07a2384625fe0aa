"""The arm below the sensor rings after a sudden change of contact: a tap, a bump, a grab.

Physical reason: the arm between its base and the wrist is not rigid (gearboxes, links, the
mount), and a quick change of the force on the tool excites its lowest modes; the tool side
of the sensor then rides on a decaying oscillation and the sensor reads its inertia's
reaction. A slow push hardly excites it, a tap or bump faster than the mode's period does.
Default: one mode at 10-40 Hz with a damping ratio of 0.05-0.2, excited by the rate of
change of the true contact force: ``y'' + 2 zeta w y' + w^2 y = gain * w * dF/dt`` per force
axis (sensor frame), so that a sudden step of ``dF`` newtons rings with a first peak of
about ``gain * dF`` (default gain 0.05-0.15 N per N).

Each sample's change of the contact force is an impulse on ``y'`` followed by the exact
free motion of the mode over the period; once the ring has died out (below 1 uN) and the
contact is steady, nothing is computed.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from robot.sim.errors.ranges import ErrorRanges

_QUIET_N = 1e-6


class ArmRinging:
    """The mode ``frequency_hz``, ``damping_ratio``, ``gain`` [N per N] driven by the contact
    force (3,) in the sensor frame; :meth:`step` once per sample."""

    def __init__(self, frequency_hz: float, damping_ratio: float, gain: float, period_s: float):
        self.frequency_hz = float(frequency_hz)
        self.damping_ratio = float(damping_ratio)
        self.gain = float(gain)
        omega = 2.0 * math.pi * self.frequency_hz
        free = np.array([[0.0, 1.0], [-omega * omega, -2.0 * damping_ratio * omega]])
        phi = expm(free * period_s)
        self._phi = tuple(float(v) for v in phi.ravel())  # row-major 2x2
        self._kick = self.gain * omega  # impulse on y' per newton of change
        self._omega = omega
        self._last = [0.0, 0.0, 0.0]  # the contact force of the last sample [N]
        self._y = [0.0, 0.0, 0.0]  # ring [N]
        self._v = [0.0, 0.0, 0.0]  # its rate [N/s]
        self._quiet = True

    @classmethod
    def draw(cls, ranges: ErrorRanges, rng: np.random.Generator, period_s: float) -> ArmRinging:
        """Frequency, damping ratio and gain uniformly within ``ranges`` (3 numbers)."""
        u = rng.random(3)
        lo_f, hi_f = ranges.ringing_hz
        lo_z, hi_z = ranges.ringing_damping
        lo_g, hi_g = ranges.ringing_gain
        return cls(
            lo_f + (hi_f - lo_f) * float(u[0]),
            lo_z + (hi_z - lo_z) * float(u[1]),
            lo_g + (hi_g - lo_g) * float(u[2]),
            period_s,
        )

    def step(self, contact_force_sensor: list[float]) -> tuple[float, float, float] | None:
        """The ring [N] (fx, fy, fz) at this sample for this sample's contact force (3 floats,
        sensor frame); None when there is none (quiet mode, steady contact)."""
        last = self._last
        changed = contact_force_sensor != last
        if self._quiet and not changed:
            return None
        p11, p12, p21, p22 = self._phi
        kick = self._kick
        y, v = self._y, self._v
        loud = False
        for i in range(3):
            vi = v[i] + kick * (contact_force_sensor[i] - last[i])
            yi = y[i]
            y[i] = p11 * yi + p12 * vi
            v[i] = p21 * yi + p22 * vi
            loud = loud or abs(y[i]) > _QUIET_N or abs(v[i]) > _QUIET_N * self._omega
        self._last = list(contact_force_sensor)
        self._quiet = not loud
        if self._quiet:
            self._y, self._v = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        return (y[0], y[1], y[2])
