"""The simulated arm's error model: everything that makes the wrist reading differ from the
rigid-body wrench the controller's model predicts, besides the bias, drift and noise of
:class:`robot.sim.sensor.WristSensor`.

:meth:`SensorErrorModel.draw` draws every part once per episode from its own child of the
generator handed in (so a part's draws never depend on another part's range):

- :class:`~robot.sim.errors.tool.ToolError` and :class:`~robot.sim.errors.tool.ObjectShape`:
  the true tool and object the simulator moves (not the nominal ones the controller knows);
- :class:`~robot.sim.errors.cable.CableWrench`: a pose-dependent wrench from the cable;
- :class:`~robot.sim.errors.swing.HoseSwing`: its hanging loop swinging as the arm accelerates;
- :class:`~robot.sim.errors.vibration.StructuralVibration`: lines growing with acceleration;
- :class:`~robot.sim.errors.ringing.ArmRinging`: the arm's mode rung by contact changes;
- :class:`~robot.sim.errors.mounting.MountingRotation`: the sensor's axes turned;
- :class:`~robot.sim.errors.dynamics.SensorDynamics`: its low-pass and latency.

Per sample (:meth:`SensorErrorModel.sense`): the physical wrench through the sensor is the
rigid-body wrench (true tool and object, the arm's true motion, the contact) plus the cable,
its swing, the vibration and the ring; the sensor reports it in its own, rotated axes, filtered and
late. :class:`~robot.sim.sensor.WristSensor` then adds bias, drift and noise and saturates.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from robot.sim.errors.cable import CableWrench
from robot.sim.errors.dynamics import SensorDynamics
from robot.sim.errors.mounting import MountingRotation
from robot.sim.errors.ranges import ErrorRanges
from robot.sim.errors.ringing import ArmRinging
from robot.sim.errors.swing import HoseSwing
from robot.sim.errors.tool import ObjectShape, ToolError
from robot.sim.errors.vibration import StructuralVibration


@dataclass
class SensorErrorModel:
    """One episode's drawn errors (ground truth: only the simulator and judges read it)."""

    tool: ToolError
    object_shape: ObjectShape
    mounting: MountingRotation
    dynamics: SensorDynamics
    cable: CableWrench
    swing: HoseSwing
    vibration: StructuralVibration
    ringing: ArmRinging

    def __post_init__(self) -> None:
        # The mounting, low-pass and latency are linear and constant: one product per sample
        # maps [y_(k-1), rigid-body wrench + extras, cable] to [y_k, z_k] (speed; a test
        # checks it against the parts one after the other).
        self._recursion = self.dynamics.recursion(self.mounting.wrench_matrix())
        self._inputs = np.zeros(18)  # [y_(k-1), wrench + extras, cable]
        self._late: deque[np.ndarray] = deque(maxlen=self.dynamics.delay_samples + 1)
        self._last_inputs = b""
        self._repeats = 0  # samples in a row with the same inputs as the one before
        #: The last :meth:`sense` found the same inputs as before and returned its settled
        #: output: with the same inputs again it would return the same bits.
        self.settled = False

    @classmethod
    def draw(
        cls, ranges: ErrorRanges, rng: np.random.Generator, period_s: float
    ) -> SensorErrorModel:
        """Every part drawn uniformly within ``ranges``, each from its own child of ``rng``."""
        tool, shape, mount, dyn, cable, vib, ring, swing = rng.spawn(8)
        return cls(
            tool=ToolError.draw(ranges, tool),
            object_shape=ObjectShape.draw(ranges, shape),
            mounting=MountingRotation.draw(ranges, mount),
            dynamics=SensorDynamics(
                float(dyn.uniform(*ranges.lowpass_hz)),
                float(dyn.uniform(*ranges.latency_s)),
                period_s,
            ),
            cable=CableWrench.draw(ranges, cable),
            swing=HoseSwing.draw(ranges, swing, period_s),
            vibration=StructuralVibration.draw(ranges, vib),
            ringing=ArmRinging.draw(ranges, ring, period_s),
        )

    def sense(
        self,
        wrench_true_sensor: np.ndarray,
        q_rad: np.ndarray,
        accel_base_m_s2: tuple[float, float, float],
        rotation_base: list[list[float]],
        contact_force_sensor: list[float],
        t_s: float,
    ) -> np.ndarray:
        """The sensor's output before bias, drift and noise [N, Nm] (6,), in its own axes.

        ``wrench_true_sensor``: the rigid-body wrench through the sensor (model's sensor
        frame); ``q_rad``: the joints now; ``accel_base_m_s2``: the flange's linear
        acceleration, gravity excluded, base frame; ``rotation_base``: the flange's
        orientation in the base frame (rows); ``contact_force_sensor``: the true contact
        force (3 floats, sensor frame); ``t_s``: sim time. The result is the caller's to
        read, not to write.
        """
        inputs = self._inputs
        inputs[6:12] = wrench_true_sensor
        inputs[12:18] = self.cable.at(q_rad)
        ax, ay, az = accel_base_m_s2
        vx, vy, vz = self.vibration.force(math.sqrt(ax * ax + ay * ay + az * az), t_s)
        tug = self.swing.step(ax, ay)
        if tug is not None:  # base-frame (x, y) into the sensor frame: R^T v
            tx, ty = tug
            r0, r1 = rotation_base[0], rotation_base[1]
            vx += tx * r0[0] + ty * r1[0]
            vy += tx * r0[1] + ty * r1[1]
            vz += tx * r0[2] + ty * r1[2]
        ring = self.ringing.step(contact_force_sensor)
        if ring is not None:
            vx, vy, vz = vx + ring[0], vy + ring[1], vz + ring[2]
        if vx or vy or vz:
            inputs[6] += vx
            inputs[7] += vy
            inputs[8] += vz
        late = self._late
        if not late:  # the sensor has seen this input forever: start in steady state
            x = self.mounting.wrench_matrix().dot(inputs[6:12] + inputs[12:18])
            inputs[:6] = x
            for _ in range(self.dynamics.delay_samples + 1):
                late.append(x)
            return x
        # Holding still, the inputs repeat and the filter settles on a fixed point: once the
        # delay line holds only that output, the same inputs give the same bits (speed).
        key = inputs.tobytes()
        if key == self._last_inputs:
            self._repeats += 1
            if self._repeats > len(late):
                self.settled = True
                return late[0]
        else:
            self._last_inputs, self._repeats = key, 0
        self.settled = False
        out = self._recursion.dot(inputs)
        inputs[:6] = out[:6]
        late.append(out[6:])
        return late[0]
