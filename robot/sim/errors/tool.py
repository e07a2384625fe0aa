"""The simulated tool and object are not the bodies the controller's model assumes.

:class:`ToolError`: the gripper on the simulated flange differs from the nominal figures the
controller is given (:data:`robot.model.ROBOTIQ_2F85`): a datasheet mass is rounded and
leaves out the coupling, screws and cable clamp (a few percent), the centre of mass is an
estimate from the housing's shape (millimetres), and the inertia is a solid-cylinder guess
(tens of percent). Default ranges: mass +-5 %, centre of mass +-5 mm per axis, inertia
+-30 %.

:class:`ObjectShape`: the controller identifies the object's mass and centre of mass at the
grasp, but not its inertia, for which it assumes a solid 8 cm cube
(:func:`handover.loop.object_inertia`). The simulated object is a solid box whose three sides
are drawn per episode (default 4-20 cm each), so its inertia differs from the cube's: a
bottle, a book or a tool handle, not always a cube.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot.model import InertialParams
from robot.sim.errors.ranges import ErrorRanges


@dataclass(frozen=True)
class ToolError:
    """How the true gripper differs from its nominal parameters.

    ``mass_scale`` [1]: true mass / nominal mass; ``com_offset_m`` (3,): true centre of mass
    minus nominal, flange frame [m]; ``inertia_scale`` [1]: true inertia tensor / nominal.
    """

    mass_scale: float
    com_offset_m: tuple[float, float, float]
    inertia_scale: float

    @classmethod
    def draw(cls, ranges: ErrorRanges, rng: np.random.Generator) -> ToolError:
        """Draw each factor uniformly within ``ranges`` (5 numbers from ``rng``)."""
        u = rng.uniform(-1.0, 1.0, 5)
        com = ranges.tool_com_error_m * u[1:4]
        return cls(
            1.0 + ranges.tool_mass_error * float(u[0]),
            (float(com[0]), float(com[1]), float(com[2])),
            1.0 + ranges.tool_inertia_error * float(u[4]),
        )

    def apply(self, nominal: InertialParams) -> InertialParams:
        """The true tool for ``nominal`` (flange frame). Scaling the whole inertia tensor keeps
        it physical (positive, triangle inequality) for any factor > 0."""
        com = tuple(c + d for c, d in zip(nominal.com_m, self.com_offset_m, strict=True))
        inertia = tuple(self.inertia_scale * v for v in nominal.inertia_kgm2)
        return InertialParams(
            nominal.mass_kg * self.mass_scale,
            (com[0], com[1], com[2]),
            (inertia[0], inertia[1], inertia[2], inertia[3], inertia[4], inertia[5]),
        )


@dataclass(frozen=True)
class ObjectShape:
    """The held object's true shape: a solid box of sides ``sides_m`` (3,) [m] along the
    flange axes, about its centre of mass."""

    sides_m: tuple[float, float, float]

    @classmethod
    def draw(cls, ranges: ErrorRanges, rng: np.random.Generator) -> ObjectShape:
        """Each side uniformly within ``ranges.object_size_m`` (3 numbers from ``rng``)."""
        low, high = ranges.object_size_m
        s = rng.uniform(low, high, 3)
        return cls((float(s[0]), float(s[1]), float(s[2])))

    def apply(self, payload: InertialParams) -> InertialParams:
        """``payload`` with its mass and centre of mass, and this box's inertia [kg m^2]."""
        a, b, c = (s * s for s in self.sides_m)
        k = payload.mass_kg / 12.0
        return InertialParams(
            payload.mass_kg, payload.com_m, (k * (b + c), k * (a + c), k * (a + b), 0.0, 0.0, 0.0)
        )
