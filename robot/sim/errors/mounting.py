"""The wrist sensor is mounted a little rotated from where the model puts it.

Physical reason: the sensor's axes are set by its housing and the flange's dowel pin, the
model's by the drawings; machining tolerances, the adapter plate and the sensor's own
calibration leave its frame turned by a degree or two about some axis (default 0.5-2 deg
about a uniformly random axis). The sensor then reports the same physical wrench in its own
axes: a force the model expects along z shows a few percent on x and y, and the weight of
the tool and object leaks into the other axes by ``sin(angle)`` of itself as the arm turns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot.sim.errors.ranges import ErrorRanges


def axis_angle_matrix(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """Rotation (3, 3) by ``angle_rad`` about the unit vector ``axis`` (Rodrigues)."""
    x, y, z = (float(v) for v in axis)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle_rad) * k + (1.0 - math.cos(angle_rad)) * (k @ k)


@dataclass(frozen=True)
class MountingRotation:
    """The true sensor frame is the model's turned by ``angle_rad`` about ``axis`` (unit, in
    the model's sensor frame)."""

    axis: tuple[float, float, float]
    angle_rad: float

    @classmethod
    def draw(cls, ranges: ErrorRanges, rng: np.random.Generator) -> MountingRotation:
        """A uniformly random axis and an angle uniform within ``ranges.mounting_deg``
        (4 numbers from ``rng``)."""
        v = rng.standard_normal(3)
        axis = v / max(float(np.linalg.norm(v)), 1e-12)
        low, high = ranges.mounting_deg
        angle = math.radians(float(rng.uniform(low, high)))
        return cls((float(axis[0]), float(axis[1]), float(axis[2])), angle)

    @property
    def rotation(self) -> np.ndarray:
        """The true sensor axes in the model's sensor frame (3, 3)."""
        return axis_angle_matrix(np.array(self.axis), self.angle_rad)

    def wrench_matrix(self) -> np.ndarray:
        """(6, 6): a wrench in the model's sensor axes to the same wrench in the true ones
        (same origin: the rotation is about the sensor's centre)."""
        rt = self.rotation.T
        m = np.zeros((6, 6))
        m[:3, :3] = rt
        m[3:, 3:] = rt
        return m
