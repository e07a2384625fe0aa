"""Inverse kinematics of the UR5e (Pinocchio): joint angles that put a frame at a pose.

:func:`solve_ik` finds joint angles that put a frame (the flange by default) at a pose, by
damped least squares on Pinocchio's frame Jacobian, within the joint limits, preferring the
solution nearest the seed configuration; :mod:`robot.trajectory` moves the arm there.
:class:`IkSolve` is the same solve in steps (the set-up, then one damped least squares
iteration per :meth:`IkSolve.step`), so that a real-time loop can spread it over its cycles;
its result is :func:`solve_ik`'s, bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Generator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from robot.errors import ParameterError, UnreachableError

if TYPE_CHECKING:
    from robot.model import UR5eModel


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
    solve = IkSolve(model, target, q_seed_rad, frame_id, settings)
    while not solve.step():
        pass
    return solve.result()


class IkSolve:
    """:func:`solve_ik` in steps: :meth:`step` runs the set-up (the reach check) or one damped
    least squares iteration and returns True once the solve has finished; :meth:`result` then
    returns the joint angles [rad] or raises what :func:`solve_ik` raises. The arguments are
    :func:`solve_ik`'s and are checked at construction (ParameterError)."""

    def __init__(
        self,
        model: UR5eModel,
        target: pin.SE3,
        q_seed_rad: np.ndarray,
        frame_id: int | None = None,
        settings: IkSettings | None = None,
    ) -> None:
        seed = np.asarray(q_seed_rad, dtype=float)
        if seed.shape != (model.nq,) or not np.all(np.isfinite(seed)):
            raise ParameterError("q_seed_rad", q_seed_rad, f"expected {model.nq} finite angles")
        self._steps = _solve_steps(model, target, seed.copy(), frame_id, settings or IkSettings())
        self._q: np.ndarray | None = None
        self._error: Exception | None = None
        self.steps = 0  # steps taken so far
        self.done = False

    def step(self) -> bool:
        """Advance the solve by one step; True once it has finished (further calls: True)."""
        if self.done:
            return True
        self.steps += 1
        try:
            next(self._steps)
        except StopIteration as stop:
            self._q = stop.value
            self.done = True
        except Exception as exc:  # the solve's own verdict (unreachable): kept for result()
            self._error = exc
            self.done = True
        return self.done

    def result(self) -> np.ndarray:
        """The joint angles [rad], shape (6,); raises the solve's error. Only once done."""
        if not self.done:
            raise RuntimeError("the IK solve has not finished: step() it first")
        if self._error is not None:
            raise self._error
        assert self._q is not None
        return self._q


def _solve_steps(
    model: UR5eModel,
    target: pin.SE3,
    seed: np.ndarray,
    frame_id: int | None,
    cfg: IkSettings,
) -> Generator[None, None, np.ndarray]:
    """The solve of :func:`solve_ik`, yielding after the set-up and after each iteration."""
    fid = model.flange_frame_id if frame_id is None else int(frame_id)
    q_min = np.asarray(model.q_min_rad, dtype=float)
    q_max = np.asarray(model.q_max_rad, dtype=float)
    data = model.model.createData()
    _check_reach(model, data, target, fid, seed)
    yield
    best_pos_err, best_rot_err = math.inf, math.inf
    solutions: list[np.ndarray] = []
    for offset in _RESTART_OFFSETS_RAD:
        q0 = np.clip(seed + offset, q_min, q_max)
        q, pos_err, rot_err = yield from _dls(model, data, target, q0, fid, q_min, q_max, cfg)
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
) -> Generator[None, None, tuple[np.ndarray, float, float]]:
    """Damped least squares from ``q0``, yielding after each iteration; returns (q [rad],
    position error [m], rotation error [rad])."""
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
        yield
    return q, pos_err, rot_err


def _nearest_turn(
    q: np.ndarray, seed: np.ndarray, q_min: np.ndarray, q_max: np.ndarray
) -> np.ndarray:
    """Shift each joint by whole turns toward the seed while staying inside the limits."""
    turns = np.round((seed - q) / (2.0 * math.pi))
    shifted = q + 2.0 * math.pi * turns
    inside = (shifted >= q_min) & (shifted <= q_max)
    return np.where(inside, shifted, q)
