"""The wrist sensor filters and lags: a first-order low-pass and a latency.

Physical reason: the strain gauges' signal is conditioned by an anti-aliasing and a digital
filter in the sensor's electronics, and the sample reaches the controller after the
conversion, the sensor bus and the robot controller's own cycle. So the reading follows the
arm's motion late and smoothed: default cut-off 50-200 Hz (a group delay of 0.8-3.2 ms at low
frequency) and a pure latency of 2-8 ms. The compensation computes the inertial wrench from
the joints *now*, so during a motion the lag leaves a residual of about the wrench's rate of
change times the lag.

The low-pass is the exact zero-order-hold discretisation of ``1 / (1 + s / (2 pi fc))`` at
the sample period; the latency is a delay line read between two samples (linear
interpolation) for a latency that is not a whole number of periods.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from robot.errors import ParameterError


class SensorDynamics:
    """Low-pass (``cutoff_hz``) then latency (``latency_s``) on each wrench axis, per sample.

    With ``y`` the low-pass output, ``d_k = y_k - y_(k-1)``, ``n`` whole periods and a
    fraction ``mu`` of one in the latency, the output ``(1 - mu) y_(k-n) + mu y_(k-n-1)`` is
    ``z_(k-n)`` with ``z_k = y_k - mu d_k``: so each sample stores one ``z`` and reads the one
    ``n`` samples old. :meth:`step` runs it on its own; the error model runs the same
    recursion fused with the mounting rotation (:meth:`recursion`).
    """

    def __init__(self, cutoff_hz: float, latency_s: float, period_s: float) -> None:
        if not (math.isfinite(cutoff_hz) and cutoff_hz > 0.0):
            raise ParameterError("cutoff_hz", cutoff_hz, "expected a cut-off > 0 Hz")
        if not (math.isfinite(latency_s) and latency_s >= 0.0):
            raise ParameterError("latency_s", latency_s, "expected a latency >= 0 s")
        self.cutoff_hz = float(cutoff_hz)
        self.latency_s = float(latency_s)
        self._alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * period_s)
        steps = latency_s / period_s
        self._whole = int(math.floor(steps + 1e-9))
        self._frac = max(0.0, steps - self._whole)
        self._late: deque[np.ndarray] = deque(maxlen=self._whole + 1)
        self._filtered: np.ndarray | None = None

    @property
    def delay_samples(self) -> int:
        """Whole sample periods in the latency."""
        return self._whole

    def recursion(self, transform: np.ndarray) -> np.ndarray:
        """(12, 18): ``[y_(k-1), u_k, v_k] -> [y_k, z_k]`` for the input ``x_k = T (u_k + v_k)``
        with ``T = transform`` (6, 6) (the mounting rotation): the low-pass and the latency's
        fraction in one product per sample (see the class docstring)."""
        a, mu = self._alpha, self._frac
        t = np.asarray(transform, dtype=float)
        m = np.zeros((12, 18))
        m[:6, :6] = (1.0 - a) * np.eye(6)
        m[:6, 6:12] = a * t
        m[:6, 12:18] = a * t
        m[6:, :6] = ((1.0 - mu) * (1.0 - a) + mu) * np.eye(6)
        m[6:, 6:12] = (1.0 - mu) * a * t
        m[6:, 12:18] = (1.0 - mu) * a * t
        return m

    def step(self, wrench: np.ndarray) -> np.ndarray:
        """The sensor's output (6,) for this sample's input ``wrench`` (6,). The array is the
        caller's to read, never to write (it is kept in the delay line).

        Before the first sample the sensor has seen this input forever (no start-up
        transient)."""
        y = self._filtered
        late = self._late
        if y is None:
            y = np.array(wrench, dtype=float)
            for _ in range(self._whole + 1):
                late.append(y)
            self._filtered = y
            return late[0]
        change = wrench - y
        change *= self._alpha
        y = y + change
        self._filtered = y
        if self._frac:
            change *= self._frac
            late.append(y - change)
        else:
            late.append(y)
        return late[0]
