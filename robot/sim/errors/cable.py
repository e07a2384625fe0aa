"""The cable and hose pull on the tool with a wrench that depends on the arm's pose.

Physical reason: the gripper's cable (and any vacuum or air hose) runs along the arm to the
tool, clamped here and there; as the joints turn it bends and twists and pulls on the tool,
through the sensor, with a force and torque that change smoothly with the configuration and
come back to the same value at the same pose (hysteresis left out). A few tenths of a newton
is typical: default 0.2-1 N peak per force axis and 0.02-0.1 Nm per torque axis over all
joint angles.

Model: per wrench axis a low-order Fourier series in each joint angle,
``w_a(q) = sum_j sum_{k=1,2} A_ajk cos(k q_j) + B_ajk sin(k q_j)``, with normal coefficients
falling as ``1/k`` (smooth), scaled so that each axis's peak ``max_q |w_a(q)|`` equals the drawn
peak. The series is a sum over joints, so that peak is exact: the sum of each joint's own
extreme, found on a 0.5 degree grid of one period.
"""

from __future__ import annotations

import math

import numpy as np

from robot.sim.errors.ranges import ErrorRanges

#: Harmonics of each joint angle in the series.
HARMONICS = 2
_GRID = np.linspace(0.0, 2.0 * math.pi, 721)


class CableWrench:
    """A smooth, periodic wrench [N, Nm] (6,) in the sensor frame as a function of the joint
    angles; ``coefficients`` (6, 24) multiply ``[cos q, sin q, cos 2q, sin 2q]``."""

    def __init__(self, coefficients: np.ndarray) -> None:
        c = np.array(coefficients, dtype=float)
        if c.shape != (6, 4 * 6):
            raise ValueError(f"expected (6, 24) coefficients, got {c.shape}")
        c.setflags(write=False)
        self.coefficients = c
        # The same series in complex form, Re(sum_m K_am exp(i h_m q_j(m))): one exp of the
        # twelve angles [q, 2q] and one product per sample (speed: a handful of numpy calls).
        self._complex = np.concatenate(
            (c[:, 0:6] - 1j * c[:, 6:12], c[:, 12:18] - 1j * c[:, 18:24]), axis=1
        )
        self._harmonic = 1j * np.repeat([1.0, 2.0], 6)
        self._angles = np.zeros(12)
        self._last_q: np.ndarray | None = None
        self._last_bytes = b""
        self._last = np.zeros(6)

    @classmethod
    def draw(cls, ranges: ErrorRanges, rng: np.random.Generator) -> CableWrench:
        """Coefficients (144 normal numbers from ``rng``) and each axis's peak (6 uniform
        numbers) drawn within ``ranges.cable_peak_n`` / ``cable_peak_nm``."""
        raw = rng.standard_normal((6, 4 * 6))
        decay = np.repeat([1.0, 1.0 / 2.0], 12)  # the second harmonic at half the weight
        raw *= decay
        peaks = np.concatenate(
            [rng.uniform(*ranges.cable_peak_n, 3), rng.uniform(*ranges.cable_peak_nm, 3)]
        )
        unscaled = cls(raw).peak()
        return cls(raw * (peaks / np.maximum(unscaled, 1e-12))[:, None])

    def peak(self) -> np.ndarray:
        """``max_q |w_a(q)|`` per axis (6,) over every joint angle."""
        c = self.coefficients
        basis = np.stack(
            [np.cos(_GRID), np.sin(_GRID), np.cos(2.0 * _GRID), np.sin(2.0 * _GRID)]
        )  # (4, G)
        highest = np.zeros(6)
        lowest = np.zeros(6)
        for j in range(6):
            per_joint = c[:, [j, 6 + j, 12 + j, 18 + j]] @ basis  # (6, G): joint j alone
            highest += per_joint.max(axis=1)
            lowest += per_joint.min(axis=1)
        return np.maximum(highest, -lowest)

    def at(self, q_rad: np.ndarray) -> np.ndarray:
        """The cable's wrench (6,) at joint angles ``q_rad`` (6,) [rad]. The last answer is
        kept for the same angles (the simulated arm holds a pose bit for bit while still,
        pushed or not); the result is read-only."""
        if q_rad is self._last_q and not q_rad.flags.writeable:
            return self._last
        key = q_rad.tobytes()
        if key == self._last_bytes:
            self._last_q = q_rad
            return self._last
        self._last_bytes = key
        angles = self._angles
        angles[:6] = q_rad
        angles[6:] = q_rad
        w = self._complex.dot(np.exp(self._harmonic * angles)).real
        w.setflags(write=False)
        self._last_q, self._last = q_rad, w
        return w
