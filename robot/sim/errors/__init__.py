"""The simulated arm's error model: the truth the controller's model does not share.

:class:`ErrorRanges` holds each part's per-episode range (``sim_configs/sensor.toml``);
:class:`SensorErrorModel` draws and applies them (see :mod:`robot.sim.errors.model`).
"""

from robot.sim.errors.cable import CableWrench
from robot.sim.errors.dynamics import SensorDynamics
from robot.sim.errors.model import SensorErrorModel
from robot.sim.errors.mounting import MountingRotation
from robot.sim.errors.ranges import ErrorRanges
from robot.sim.errors.ringing import ArmRinging
from robot.sim.errors.swing import HoseSwing
from robot.sim.errors.tool import ObjectShape, ToolError
from robot.sim.errors.vibration import StructuralVibration

__all__ = [
    "ArmRinging",
    "CableWrench",
    "ErrorRanges",
    "HoseSwing",
    "MountingRotation",
    "ObjectShape",
    "SensorDynamics",
    "SensorErrorModel",
    "StructuralVibration",
    "ToolError",
]
