"""Jerk-limited joint trajectories for the arm (Ruckig): one joint sample per control cycle.

:class:`JointTrajectory` turns joint goals into one joint sample per 500 Hz control cycle with
Ruckig's online trajectory generator. A new goal may be given at any time, mid-motion: Ruckig
plans from the current position, velocity and acceleration, so the command stays continuous
in acceleration. :meth:`JointTrajectory.stop` brings the arm to rest smoothly through Ruckig's
velocity interface (target velocity zero); :meth:`JointTrajectory.hold` does the same but
keeps the goal for :meth:`JointTrajectory.resume`. Intermediate waypoints are not used: the
community edition computes them in a cloud service, which a real-time loop cannot call.

Default limits are slow, for work near a person: 0.5 rad/s, 1.0 rad/s^2 and 5 rad/s^3 on every
joint (the UR5e datasheet allows 3.14 rad/s). The joint goals come from :mod:`robot.ik`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import ruckig

from robot.errors import ParameterError, TrajectoryError

#: Number of joints of the UR5e.
N_JOINTS = 6
#: The UR5e's control period [s] (500 Hz).
CONTROL_PERIOD_S = 0.002
#: Datasheet joint speed, 180 deg/s [rad/s]: no configuration may exceed it.
DATASHEET_VELOCITY_RAD_S = math.pi

Limit = float | tuple[float, ...]


@dataclass(frozen=True)
class MotionLimits:
    """Kinematic limits of a joint trajectory, one float for all joints or six per joint.

    Defaults are for work near a person: 0.5 rad/s, 1.0 rad/s^2, 5.0 rad/s^3.
    """

    max_velocity_rad_s: Limit = 0.5
    max_acceleration_rad_s2: Limit = 1.0
    max_jerk_rad_s3: Limit = 5.0

    def __post_init__(self) -> None:
        for name in ("max_velocity_rad_s", "max_acceleration_rad_s2", "max_jerk_rad_s3"):
            value = getattr(self, name)
            values = _as_tuple(value)
            if values is None:
                raise ParameterError(name, value, f"expected one number or {N_JOINTS} numbers")
            if not all(math.isfinite(v) and v > 0.0 for v in values):
                raise ParameterError(name, value, "every limit must be finite and > 0")
        too_fast = max(_as_tuple(self.max_velocity_rad_s) or ())
        if too_fast > DATASHEET_VELOCITY_RAD_S:
            raise ParameterError(
                "max_velocity_rad_s",
                self.max_velocity_rad_s,
                f"exceeds the UR5e's joint speed of {DATASHEET_VELOCITY_RAD_S:.3f} rad/s",
            )

    def per_joint(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (velocity [rad/s], acceleration [rad/s^2], jerk [rad/s^3]), each shape (6,)."""
        return (
            _broadcast(self.max_velocity_rad_s),
            _broadcast(self.max_acceleration_rad_s2),
            _broadcast(self.max_jerk_rad_s3),
        )


def _as_tuple(value: object) -> tuple[float, ...] | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, int | float):
        return (float(value),)
    if isinstance(value, tuple | list) and len(value) == N_JOINTS:
        if all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
            return tuple(float(v) for v in value)
    return None


def _broadcast(value: Limit) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (N_JOINTS,)).copy()


class JointSample(NamedTuple):
    """One commanded joint state: position [rad], velocity [rad/s], acceleration [rad/s^2]."""

    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    ddq_rad_s2: np.ndarray


class JointTrajectory:
    """Online jerk-limited joint trajectory: one :class:`JointSample` per control cycle.

    States: at rest (``done``), moving to a goal (:meth:`set_target`), stopping (:meth:`stop`,
    :meth:`hold`). A goal reached with a non-zero target velocity is followed by a smooth stop,
    so the command never coasts. ``done`` is true when the command is at rest with nothing
    pending; ``holding`` when a :meth:`hold` keeps a goal for :meth:`resume`.
    """

    def __init__(
        self,
        q0_rad: np.ndarray,
        limits: MotionLimits | None = None,
        dt_s: float = CONTROL_PERIOD_S,
        q_min_rad: np.ndarray | None = None,
        q_max_rad: np.ndarray | None = None,
    ) -> None:
        q0 = np.asarray(q0_rad, dtype=float)
        if q0.shape != (N_JOINTS,) or not np.all(np.isfinite(q0)):
            raise ParameterError("q0_rad", q0_rad, f"expected {N_JOINTS} finite joint angles")
        if not (math.isfinite(dt_s) and 0.0 < dt_s <= 0.1):
            raise ParameterError("dt_s", dt_s, "expected a control period in (0, 0.1] s")
        self.limits = limits or MotionLimits()
        self.dt_s = float(dt_s)
        self._q_min = None if q_min_rad is None else np.asarray(q_min_rad, dtype=float)
        self._q_max = None if q_max_rad is None else np.asarray(q_max_rad, dtype=float)
        self._otg = ruckig.Ruckig(N_JOINTS, self.dt_s)
        self._inp = ruckig.InputParameter(N_JOINTS)
        self._out = ruckig.OutputParameter(N_JOINTS)
        v_max, a_max, j_max = self.limits.per_joint()
        self._inp.max_velocity = v_max.tolist()
        self._inp.max_acceleration = a_max.tolist()
        self._inp.max_jerk = j_max.tolist()
        zeros = np.zeros(N_JOINTS)
        self._sample = JointSample(_frozen(q0), _frozen(zeros), _frozen(zeros))
        self._active = False
        self._goal: np.ndarray | None = None
        self._held_goal: tuple[np.ndarray, np.ndarray] | None = None
        self.last_calculation_us = 0.0

    # -- state -------------------------------------------------------------------------------
    @property
    def sample(self) -> JointSample:
        """The latest commanded joint state (read-only arrays)."""
        return self._sample

    @property
    def done(self) -> bool:
        """True when the command is at rest and no motion is pending."""
        return not self._active

    @property
    def holding(self) -> bool:
        """True while a :meth:`hold` keeps a goal for :meth:`resume`."""
        return self._held_goal is not None

    @property
    def goal_rad(self) -> np.ndarray | None:
        """The current position goal [rad], or None when stopping or at rest."""
        return None if self._goal is None else self._goal.copy()

    # -- commands ----------------------------------------------------------------------------
    def set_target(self, q_goal_rad: np.ndarray, dq_goal_rad_s: np.ndarray | None = None) -> None:
        """Plan to ``q_goal_rad`` [rad] from the current state; callable mid-motion.

        ``dq_goal_rad_s`` [rad/s] is the velocity on arrival (zero by default); it must lie
        within the velocity limit. Clears a pending :meth:`hold`.
        """
        goal = np.asarray(q_goal_rad, dtype=float)
        if goal.shape != (N_JOINTS,) or not np.all(np.isfinite(goal)):
            raise ParameterError("q_goal_rad", q_goal_rad, f"expected {N_JOINTS} finite angles")
        if self._q_min is not None and np.any(goal < self._q_min):
            raise ParameterError("q_goal_rad", goal.tolist(), "below the joint lower limit")
        if self._q_max is not None and np.any(goal > self._q_max):
            raise ParameterError("q_goal_rad", goal.tolist(), "above the joint upper limit")
        v_goal = np.zeros(N_JOINTS) if dq_goal_rad_s is None else np.asarray(dq_goal_rad_s, float)
        v_max = self.limits.per_joint()[0]
        if v_goal.shape != (N_JOINTS,) or not np.all(np.abs(v_goal) <= v_max):
            raise ParameterError(
                "dq_goal_rad_s", dq_goal_rad_s, "expected 6 velocities within the velocity limit"
            )
        self._inp.control_interface = ruckig.ControlInterface.Position
        self._inp.target_position = goal.tolist()
        self._inp.target_velocity = v_goal.tolist()
        self._inp.target_acceleration = [0.0] * N_JOINTS
        self._goal = goal.copy()
        self._held_goal = None
        self._start_from_sample()

    def stop(self) -> None:
        """Bring the command smoothly to rest (Ruckig velocity interface, target velocity 0)."""
        self._goal = None
        self._held_goal = None
        self._brake()

    def hold(self) -> None:
        """Stop smoothly like :meth:`stop` but keep the goal; :meth:`resume` continues to it."""
        if self._goal is not None:
            self._held_goal = (self._goal.copy(), np.asarray(self._inp.target_velocity, float))
        self._goal = None
        self._brake()

    def resume(self) -> None:
        """Continue to the goal a :meth:`hold` kept; does nothing when no goal is held."""
        if self._held_goal is not None:
            goal, v_goal = self._held_goal
            self.set_target(goal, v_goal)

    def step(self) -> JointSample:
        """Advance one control period and return the commanded joint state for this cycle."""
        if not self._active:
            self.last_calculation_us = 0.0
            return self._sample
        result = self._otg.update(self._inp, self._out)
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise TrajectoryError(f"ruckig failed with {result} from {self._sample.q_rad}")
        out = self._out
        self.last_calculation_us = float(out.calculation_duration)
        # One (3, 6) array, read-only, whose rows are the sample (one conversion, not three).
        rows = np.array((out.new_position, out.new_velocity, out.new_acceleration))
        rows.setflags(write=False)
        self._sample = JointSample(rows[0], rows[1], rows[2])
        self._out.pass_to_input(self._inp)
        if result == ruckig.Result.Finished:
            moving = np.any(np.asarray(self._out.new_velocity) != 0.0)
            if self._inp.control_interface == ruckig.ControlInterface.Position and moving:
                self._goal = None
                self._brake()  # arrived with a velocity: stop rather than coast
            else:
                self._goal = None
                self._active = False
                zeros = _frozen(np.zeros(N_JOINTS))
                self._sample = JointSample(self._sample.q_rad, zeros, zeros)
        return self._sample

    # -- internals ---------------------------------------------------------------------------
    def _brake(self) -> None:
        self._inp.control_interface = ruckig.ControlInterface.Velocity
        self._inp.target_velocity = [0.0] * N_JOINTS
        self._inp.target_acceleration = [0.0] * N_JOINTS
        self._start_from_sample()

    def _start_from_sample(self) -> None:
        self._inp.current_position = self._sample.q_rad.tolist()
        self._inp.current_velocity = self._sample.dq_rad_s.tolist()
        self._inp.current_acceleration = self._sample.ddq_rad_s2.tolist()
        self._active = True


def _frozen(a: np.ndarray) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out
