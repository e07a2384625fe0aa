"""The emulated controller's joint motion: one servo target per 2 ms tick.

The control script's commands become targets here: ``servoj`` (the latest target reached
linearly over the command's ``t``, then the simulated arm's servo lag, which is UR's servoJ
with lookahead 0.03 s, see ``sim_configs/robot.toml``), ``movej`` and the stops (``stopj``,
``stopl``: a Ruckig trajectory from the current target and its rate). A servo target whose
step needs more than the UR5e's joint speed (pi rad/s) is refused with :class:`ServoLimit`,
which the controller turns into a protective stop, as a real controller does.
"""

from __future__ import annotations

import math

import numpy as np
import ruckig

#: The UR5e's joint speed limit (datasheet: 180 deg/s) [rad/s].
JOINT_SPEED_LIMIT_RAD_S = math.pi
_JOINTS = 6


class ServoLimit(Exception):
    """A servo target the arm cannot follow (the message names the joint and the speed)."""


class JointMotion:
    """The servo target, tick by tick: held, servoing, or on a trajectory."""

    def __init__(self, q0_rad: np.ndarray, period_s: float) -> None:
        self.period_s = period_s
        self.target_rad = np.array(q0_rad, dtype=float)
        self.velocity_rad_s = np.zeros(_JOINTS)
        self.mode = "hold"  # hold | servo | trajectory
        self._increment = np.zeros(_JOINTS)
        self._servo_ticks_left = 0
        self._otg = ruckig.Ruckig(_JOINTS, period_s)
        self._inp = ruckig.InputParameter(_JOINTS)
        self._out = ruckig.OutputParameter(_JOINTS)
        self.lookahead_time_s = 0.1
        self.gain = 300.0

    # --- commands ------------------------------------------------------------------------

    def servo(self, q_rad: np.ndarray, time_s: float, lookahead_s: float, gain: float) -> None:
        """One ``servoj(q, t=time_s, ...)``: reach ``q_rad`` linearly over ``time_s``.

        Called every tick with the script's latest target; a new call starts only once the
        last one's ``t`` has run out, as the script's servo thread does."""
        if self.mode == "servo" and self._servo_ticks_left > 0:
            return
        q = np.asarray(q_rad, dtype=float)
        if q.shape != (_JOINTS,) or not np.isfinite(q).all():
            raise ServoLimit(f"servoj target {list(q)} is not six finite joint angles")
        ticks = max(1, int(round(max(time_s, self.period_s) / self.period_s)))
        step = (q - self.target_rad) / ticks
        speed = np.abs(step) / self.period_s
        joint = int(np.argmax(speed))
        if speed[joint] > JOINT_SPEED_LIMIT_RAD_S:
            raise ServoLimit(
                f"joint {joint}: servo target {q[joint] - self.target_rad[joint]:+.4f} rad away "
                f"over {ticks * self.period_s * 1e3:.0f} ms needs {speed[joint]:.2f} rad/s "
                f"(limit {JOINT_SPEED_LIMIT_RAD_S:.2f} rad/s)"
            )
        self.mode = "servo"
        self._increment = step
        self._servo_ticks_left = ticks
        self.lookahead_time_s = float(lookahead_s)
        self.gain = float(gain)

    def move_to(self, q_rad: np.ndarray, speed_rad_s: float, acceleration_rad_s2: float) -> None:
        """``movej``: a trajectory to ``q_rad`` within the speed and acceleration."""
        speed = min(max(speed_rad_s, 1e-3), JOINT_SPEED_LIMIT_RAD_S)
        accel = max(acceleration_rad_s2, 1e-3)
        inp = self._start()
        inp.control_interface = ruckig.ControlInterface.Position
        inp.target_position = [float(v) for v in q_rad]
        inp.target_velocity = [0.0] * _JOINTS
        inp.max_velocity = [speed] * _JOINTS
        inp.max_acceleration = [accel] * _JOINTS
        inp.max_jerk = [accel * 50.0] * _JOINTS  # movej is trapezoidal: a stiff jerk
        self.mode = "trajectory"

    def stop(self, deceleration_rad_s2: float) -> None:
        """``stopj``/``stopl``: decelerate the target to rest at ``deceleration_rad_s2``."""
        accel = max(deceleration_rad_s2, 1e-3)
        inp = self._start()
        inp.control_interface = ruckig.ControlInterface.Velocity
        inp.target_velocity = [0.0] * _JOINTS
        inp.target_acceleration = [0.0] * _JOINTS
        inp.max_velocity = [JOINT_SPEED_LIMIT_RAD_S] * _JOINTS
        inp.max_acceleration = [accel] * _JOINTS
        inp.max_jerk = [accel * 50.0] * _JOINTS
        self.mode = "trajectory"

    def _start(self) -> ruckig.InputParameter:
        inp = self._inp
        inp.current_position = [float(v) for v in self.target_rad]
        speed = np.clip(self.velocity_rad_s, -JOINT_SPEED_LIMIT_RAD_S, JOINT_SPEED_LIMIT_RAD_S)
        inp.current_velocity = [float(v) for v in speed]
        inp.current_acceleration = [0.0] * _JOINTS
        self._servo_ticks_left = 0
        return inp

    # --- one tick ------------------------------------------------------------------------

    @property
    def moving(self) -> bool:
        """A trajectory (movej or a stop) is under way."""
        return self.mode == "trajectory"

    def step(self) -> np.ndarray:
        """This tick's target [rad] (6,)."""
        previous = self.target_rad
        if self.mode == "servo" and self._servo_ticks_left > 0:
            self.target_rad = previous + self._increment
            self._servo_ticks_left -= 1
        elif self.mode == "trajectory":
            result = self._otg.update(self._inp, self._out)
            if result not in (ruckig.Result.Working, ruckig.Result.Finished):
                self.mode = "hold"  # a refused plan: hold where the target is
            else:
                self.target_rad = np.array(self._out.new_position)
                self._out.pass_to_input(self._inp)
                if result == ruckig.Result.Finished:
                    self.mode = "hold"
        self.velocity_rad_s = (self.target_rad - previous) / self.period_s
        return self.target_rad

    def hold_here(self, q_rad: np.ndarray) -> None:
        """Hold ``q_rad`` (the arm's actual joints after a stop) from now on."""
        self.target_rad = np.array(q_rad, dtype=float)
        self.velocity_rad_s = np.zeros(_JOINTS)
        self.mode = "hold"
        self._servo_ticks_left = 0
