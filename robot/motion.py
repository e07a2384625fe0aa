"""Arm motion: jerk-limited joint trajectories (Ruckig) and inverse kinematics (Pinocchio).

:class:`JointTrajectory` turns joint goals into one joint sample per 500 Hz control cycle with
Ruckig's online trajectory generator. A new goal may be given at any time, mid-motion: Ruckig
plans from the current position, velocity and acceleration, so the command stays continuous
in acceleration. :meth:`JointTrajectory.stop` brings the arm to rest smoothly through Ruckig's
velocity interface (target velocity zero); :meth:`JointTrajectory.hold` does the same but
keeps the goal for :meth:`JointTrajectory.resume`. Intermediate waypoints are not used: the
community edition computes them in a cloud service, which a real-time loop cannot call.

:func:`solve_ik` finds joint angles that put a frame (the flange by default) at a pose, by
damped least squares on Pinocchio's frame Jacobian, within the joint limits, preferring the
solution nearest the seed configuration.

Default limits are slow, for work near a person: 0.5 rad/s, 1.0 rad/s^2 and 5 rad/s^3 on every
joint (the UR5e datasheet allows 3.14 rad/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin
import ruckig

from robot.errors import ParameterError, RobotError, UnreachableError

if TYPE_CHECKING:
    from robot.model import UR5eModel

#: Number of joints of the UR5e.
N_JOINTS = 6
#: The UR5e's control period [s] (500 Hz).
CONTROL_PERIOD_S = 0.002
#: Datasheet joint speed, 180 deg/s [rad/s]: no configuration may exceed it.
DATASHEET_VELOCITY_RAD_S = math.pi

Limit = float | tuple[float, ...]


class TrajectoryError(RobotError):
    """Ruckig refused to compute a trajectory (an internal fault, not a user input)."""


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


@dataclass(frozen=True)
class IkSettings:
    """Damped least squares settings: tolerances [m], [rad], damping [-], iterations per start."""

    position_tolerance_m: float = 1e-5
    rotation_tolerance_rad: float = 1e-4
    damping: float = 1e-6
    max_iterations: int = 100
    step_scale: float = 1.0
    max_step_rad: float = 0.2

    def __post_init__(self) -> None:
        for name in (
            "position_tolerance_m",
            "rotation_tolerance_rad",
            "damping",
            "step_scale",
            "max_step_rad",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ParameterError(name, value, "expected a finite number > 0")
        if self.step_scale > 1.0:
            raise ParameterError("step_scale", self.step_scale, "expected at most 1")
        if self.max_iterations < 1:
            raise ParameterError("max_iterations", self.max_iterations, "expected at least 1")


#: Restart offsets [rad] from the seed, tried in order when the seed itself does not converge:
#: the other shoulder side, elbow up/down and wrist flips cover the UR5e's solution branches.
_RESTART_OFFSETS_RAD = np.array(
    [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, math.pi / 2, 0.0],
        [0.0, 0.0, 0.0, 0.0, -math.pi / 2, 0.0],
        [0.0, -0.6, 1.2, -0.6, 0.0, 0.0],
        [0.0, 0.6, -1.2, 0.6, 0.0, 0.0],
        [math.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0],
        [-math.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, -0.6, 1.2, -0.6, math.pi / 2, 0.0],
        [0.0, 0.6, -1.2, 0.6, -math.pi / 2, 0.0],
        [math.pi, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.3, -1.0, 1.8, -0.8, 1.0, 0.5],
        [-0.3, 1.0, -1.8, 0.8, -1.0, -0.5],
    ]
)


def solve_ik(
    model: UR5eModel,
    target: pin.SE3,
    q_seed_rad: np.ndarray,
    frame_id: int | None = None,
    settings: IkSettings | None = None,
) -> np.ndarray:
    """Return joint angles [rad], shape (6,), placing ``frame_id`` (default: the flange) at
    ``target`` (a pose in the base frame), within the model's joint limits.

    Damped least squares on the frame Jacobian with the pose error ``pin.log6`` in the frame.
    The seed is tried first and its solution returned when it converges; otherwise a fixed set
    of restarts around the seed is tried and the converged solution nearest the seed is
    returned (each joint is moved by whole turns toward the seed where the limits allow).
    Raises UnreachableError naming the target position and the best residual otherwise.
    """
    cfg = settings or IkSettings()
    fid = model.flange_frame_id if frame_id is None else int(frame_id)
    seed = np.asarray(q_seed_rad, dtype=float)
    if seed.shape != (model.nq,) or not np.all(np.isfinite(seed)):
        raise ParameterError("q_seed_rad", q_seed_rad, f"expected {model.nq} finite angles")
    q_min = np.asarray(model.q_min_rad, dtype=float)
    q_max = np.asarray(model.q_max_rad, dtype=float)
    data = model.model.createData()
    _check_reach(model, data, target, fid, seed)
    best_pos_err, best_rot_err = math.inf, math.inf
    solutions: list[np.ndarray] = []
    for offset in _RESTART_OFFSETS_RAD:
        q0 = np.clip(seed + offset, q_min, q_max)
        q, pos_err, rot_err = _dls(model, data, target, q0, fid, q_min, q_max, cfg)
        if pos_err + rot_err < best_pos_err + best_rot_err:
            best_pos_err, best_rot_err = pos_err, rot_err
        if pos_err <= cfg.position_tolerance_m and rot_err <= cfg.rotation_tolerance_rad:
            solutions.append(_nearest_turn(q, seed, q_min, q_max))
            if not np.any(offset):
                return solutions[0]
    if not solutions:
        p = np.asarray(target.translation, dtype=float)
        raise UnreachableError(
            f"no joint configuration within the joint limits reaches the target at "
            f"[{p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}] m (base frame); best residual "
            f"{best_pos_err * 1000:.1f} mm and {math.degrees(best_rot_err):.2f} deg after "
            f"{len(_RESTART_OFFSETS_RAD)} starts"
        )
    distances = [float(np.linalg.norm(s - seed)) for s in solutions]
    return solutions[int(np.argmin(distances))]


def _check_reach(
    model: UR5eModel, data: pin.Data, target: pin.SE3, fid: int, seed: np.ndarray
) -> None:
    """Refuse at once a target farther from the shoulder than the links can stretch.

    Joint 2's origin lies on joint 1's axis (the UR's DH offset d1), so it does not move; no
    configuration puts the frame farther from it than the sum of the link offsets after it.
    """
    pin.forwardKinematics(model.model, data, seed)
    shoulder = np.asarray(data.oMi[2].translation)
    frame = model.model.frames[fid]
    links = [model.model.jointPlacements[j].translation for j in range(3, frame.parentJoint + 1)]
    reach_m = sum(float(np.linalg.norm(t)) for t in links)
    reach_m += float(np.linalg.norm(frame.placement.translation))
    distance_m = float(np.linalg.norm(np.asarray(target.translation) - shoulder))
    if distance_m > reach_m:
        p = np.asarray(target.translation, dtype=float)
        raise UnreachableError(
            f"the target at [{p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}] m (base frame) is "
            f"{distance_m:.3f} m from the shoulder, beyond the arm's {reach_m:.3f} m "
            f"(residual at least {(distance_m - reach_m) * 1000:.1f} mm)"
        )


def _dls(
    model: UR5eModel,
    data: pin.Data,
    target: pin.SE3,
    q0: np.ndarray,
    fid: int,
    q_min: np.ndarray,
    q_max: np.ndarray,
    cfg: IkSettings,
) -> tuple[np.ndarray, float, float]:
    """Damped least squares from ``q0``; returns (q [rad], position error [m], rotation [rad])."""
    q = q0.copy()
    eye = np.eye(6)
    pos_err = rot_err = math.inf
    best, since_best = math.inf, 0
    for _ in range(cfg.max_iterations):
        pin.forwardKinematics(model.model, data, q)
        pin.updateFramePlacement(model.model, data, fid)
        current_to_target = data.oMf[fid].actInv(target)
        err = pin.log6(current_to_target).vector
        pos_err = float(np.linalg.norm(err[:3]))
        rot_err = float(np.linalg.norm(err[3:]))
        if pos_err <= cfg.position_tolerance_m and rot_err <= cfg.rotation_tolerance_rad:
            break
        # Stuck (an unreachable target, a joint limit): stop after 10 steps without progress.
        if pos_err + rot_err < 0.99 * best:
            best, since_best = pos_err + rot_err, 0
        else:
            since_best += 1
            if since_best >= 10:
                break
        jac = pin.computeFrameJacobian(model.model, data, q, fid, pin.ReferenceFrame.LOCAL)
        jac = -pin.Jlog6(current_to_target.inverse()) @ jac
        # Levenberg-Marquardt style damping: grows with the error, small near the solution.
        damp = cfg.damping + 1e-3 * float(err @ err)
        dq = -cfg.step_scale * (jac.T @ np.linalg.solve(jac @ jac.T + damp * eye, err))
        # A bounded step keeps the iterate on the seed's solution branch.
        largest = float(np.max(np.abs(dq)))
        if largest > cfg.max_step_rad:
            dq *= cfg.max_step_rad / largest
        q = np.clip(q + dq, q_min, q_max)
    return q, pos_err, rot_err


def _nearest_turn(
    q: np.ndarray, seed: np.ndarray, q_min: np.ndarray, q_max: np.ndarray
) -> np.ndarray:
    """Shift each joint by whole turns toward the seed while staying inside the limits."""
    turns = np.round((seed - q) / (2.0 * math.pi))
    shifted = q + 2.0 * math.pi * turns
    inside = (shifted >= q_min) & (shifted <= q_max)
    return np.where(inside, shifted, q)
