"""Joint dynamics of the simulated UR5e: a lagged servo reference, a computed-torque servo and
Pinocchio's forward dynamics (``pin.aba``) with the external wrench on the last body.

Per joint the reference ``r`` follows the commanded target ``u`` through a critically damped
second-order filter (ramp lag ``lag_s``, like servoJ's lookahead 0.03 s), and the servo
asks for ``ddq_des = ddr + Kp (r - q) + Kd (dr - dq)``. The torque is
``tau = rnea(q, dq, ddq_des)`` on the arm with its current flange load and the true
acceleration is ``ddq = aba(q, dq, tau, fext)``: without contact the arm follows the
reference exactly (then ``aba`` would return ``ddq_des`` to rounding, so the pair is
skipped), a contact wrench deflects it (``d = ddq - ddq_des = M(q)^-1 J^T f``, found with
one ``aba`` on a gravity-free copy at zero velocity and torque) as far as the servo's
stiffness allows. Given ``u`` and ``d`` over a period the state
``(r, dr, q, dq)`` evolves linearly, so it is advanced with the exact zero-order-hold
discretisation (computed once with ``scipy.linalg.expm``): stable for any gain at 2 ms.
The reference and the joints are then held within the joint speed and range limits.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from scipy.linalg import expm

from robot.errors import ParameterError
from robot.model import UR5eModel
from robot.sim.params import ArmParams


class ArmDynamics:
    """State (q, dq, ddq) of the true arm, advanced one period at a time."""

    def __init__(self, model: UR5eModel, params: ArmParams, q0_rad: np.ndarray) -> None:
        q0 = np.array(q0_rad, dtype=float).reshape(6)
        inside = np.all(q0 >= model.q_min_rad) and np.all(q0 <= model.q_max_rad)
        if not np.all(np.isfinite(q0)) or not inside:
            raise ParameterError("q0_rad", q0_rad, "must be finite and within the joint range")
        self.params = params
        self._dt = params.period_s / params.substeps
        w = 2.0 / params.lag_s  # a critically damped 2nd order lags a ramp by 2 / w
        omega = 2.0 * math.pi * params.servo_bandwidth_hz
        kp, kd = omega * omega, 2.0 * params.servo_damping_ratio * omega
        # The state x = [r, dr, q, dq] (rows of 6) with the target moving linearly from the
        # last one u_prev to the new one u_new over the period (first-order hold: the
        # reference's acceleration does not jump when a new target arrives) and the
        # contact's disturbance d: d/dt [x, u, du, d] = A [x, u, du, d], exactly integrated.
        ddq_row = [kp - w * w, kd - 2.0 * w, -kp, -kd]  # ddq_des = row . x + w^2 u
        a = np.zeros((7, 7))
        a[0, 1] = 1.0
        a[1, [0, 1, 4]] = [-w * w, -2.0 * w, w * w]
        a[2, 3] = 1.0
        a[3, :4] = ddq_row
        a[3, 4] = w * w
        a[3, 6] = 1.0
        a[4, 5] = 1.0
        transition = expm(a * self._dt)[:4, :]
        self._row = np.array(ddq_row)
        self._w2 = w * w
        # Per sub-step k, one matrix maps z = [x, u_prev, u_new, d] to [x_next, ddq_des_next]
        # (the fifth row: row . x_next + w^2 u at the sub-step's end), so a step is one matmul.
        n = params.substeps
        self._step_matrices = []
        for k in range(n):
            to_hold = np.eye(7)  # [x, u_prev, u_new, d] -> [x, u at the sub-step start, du, d]
            to_hold[4, 4:6] = [1.0 - k / n, k / n]
            to_hold[5, 4:6] = [-1.0 / params.period_s, 1.0 / params.period_s]
            step = transition @ to_hold
            demand = self._row @ step
            demand[4:6] += self._w2 * np.array([1.0 - (k + 1) / n, (k + 1) / n])
            self._step_matrices.append(np.vstack([step, demand]))
        qmin, qmax, vmax = model.q_min_rad, model.q_max_rad, model.dq_max_rad_s
        self._lo = np.vstack([qmin, -vmax, qmin, -vmax])
        self._hi = np.vstack([qmax, vmax, qmax, vmax])
        #: Inside +-safe no state entry can be at its limit (per entry: angles within their
        #: range, rates within the speed limit), so one comparison rules out every clip.
        self._safe = np.minimum(self._hi, -self._lo)
        self.q_min_rad, self.q_max_rad = np.array(qmin), np.array(qmax)
        #: Rows: reference [rad], its rate [rad/s], joints [rad], joint speeds [rad/s].
        self._x = np.vstack([q0, np.zeros(6), q0, np.zeros(6)])
        self._x.setflags(write=False)
        #: Work buffer z = [x, u_prev, u_new, d]: the step matrices' input.
        self._z = np.vstack([self._x, q0, q0, np.zeros(6)])
        self._clip_buffer = np.zeros(6)
        self._target_moved = False
        self._last_z_bytes = b""  # z at the start of the last step without contact
        self._ddq_des = self._row @ self._x + self._w2 * q0
        self.q_rad = self._x[2]
        self.dq_rad_s = self._x[3]
        self.ddq_rad_s2 = np.zeros(6)
        self.set_model(model.model)
        self._fext: pin.StdVec_Force | None = None
        self._fext_last = pin.Force.Zero()  # the last body's entry of _fext once made
        #: Without contact, ``aba(rnea(ddq_des))`` is ``ddq_des`` to rounding (the servo uses
        #: the true model), so the pair is skipped then (speed; a test checks it changes
        #: nothing). With contact both always run.
        self.skip_free_dynamics = True

    @property
    def ref_rad(self) -> np.ndarray:
        """The lagged reference the servo tracks [rad] (6,)."""
        return self._x[0].copy()

    def set_model(self, model: pin.Model) -> None:
        """Use ``model`` (arm + tool + whatever is attached now) from the next step on."""
        self._model = model
        self._data = model.createData()
        # The contact's effect on the computed-torque servo is d = M(q)^-1 J^T f: one aba on a
        # copy without gravity at zero velocity and torque gives exactly that (the same as
        # aba(rnea(ddq_des), fext) - ddq_des, in one call instead of two).
        self._model_free = model.copy()
        self._model_free.gravity = pin.Motion.Zero()
        self._data_free = self._model_free.createData()
        self._zeros = np.zeros(model.nv)

    def set_external_wrench_joint6(self, wrench_joint6: np.ndarray | None) -> None:
        """External wrench [N, Nm] on the last body, in joint 6's frame; None for no contact."""
        if wrench_joint6 is None:
            self._fext = None
            self._z[6] = 0.0  # no contact, no disturbance
            return
        if self._fext is None:  # one vector per contact, updated in place while it lasts
            self._fext = pin.StdVec_Force()
            for _ in range(self._model.njoints):
                self._fext.append(pin.Force.Zero())
            self._fext_last = self._fext[self._model.njoints - 1]  # a reference, not a copy
        self._fext_last.vector = np.asarray(wrench_joint6, dtype=float)

    def command(self, q_target_rad: np.ndarray) -> None:
        """Hold ``q_target_rad`` [rad] (6,), clipped to the joint range, as the servo's target."""
        np.maximum(q_target_rad, self.q_min_rad, out=self._clip_buffer)
        np.minimum(self._clip_buffer, self.q_max_rad, out=self._z[5])  # straight into u_new
        self._target_moved = True

    @property
    def target_rad(self) -> np.ndarray:
        """The target [rad] (6,) the servo is heading for (after range clipping)."""
        return self._z[5].copy()

    def _clip(self, x_new: np.ndarray) -> np.ndarray:
        """The state held within the speed and range limits; a joint at a range end stops."""
        x = np.minimum(np.maximum(x_new, self._lo), self._hi)
        x[3] = np.where(x_new[2] != x[2], 0.0, x[3])
        return x

    def step(self) -> None:
        """Advance one control period (``substeps`` exact steps); ``ddq_rad_s2`` is then the
        true acceleration at the new state."""
        model, data, fext = self._model, self._data, self._fext
        z, safe = self._z, self._safe
        full = fext is not None or not self.skip_free_dynamics
        if not full:
            # Without contact a step is a function of z alone. Holding still, the servo sits
            # at an exact fixed point (a third of the shipped episodes' cycles): the same z as
            # last step gives the same bits, so the last state stands (speed).
            z_bytes = z.tobytes()
            if z_bytes == self._last_z_bytes:
                if self._target_moved:
                    z[4] = z[5]
                    self._target_moved = False
                return
            self._last_z_bytes = z_bytes
        else:
            self._last_z_bytes = b""
        ddq_des = self._ddq_des
        q, dq = self.q_rad, self.dq_rad_s  # views of the state's rows 2 and 3
        x = self._x
        n = self.params.substeps
        for k, m in enumerate(self._step_matrices):
            if fext is not None:
                zeros = self._zeros
                z[6] = pin.aba(self._model_free, self._data_free, q, zeros, zeros, fext)
            elif full:  # only when the no-contact shortcut is switched off (a test checks it)
                tau = pin.rnea(model, data, q, dq, ddq_des)
                z[6] = pin.aba(model, data, q, dq, tau) - ddq_des
            y = m.dot(z)
            y.setflags(write=False)  # its rows are handed out as q_rad / dq_rad_s
            x = y[:4]
            ddq_des = y[4]
            # One comparison rules out every limit at once (speed: the usual case);
            # count_nonzero is a plain C call, ndarray.any() a ~2 us reduction.
            if np.count_nonzero(np.abs(x) > safe):
                x = self._clip(x)
                x.setflags(write=False)
                u_end = z[4] + (z[5] - z[4]) * ((k + 1) / n)
                ddq_des = self._row.dot(x) + self._w2 * u_end
            z[:4] = x
            q, dq = x[2], x[3]
        if self._target_moved:
            z[4] = z[5]  # the new target becomes the next period's starting point
            self._target_moved = False
        self._x, self._ddq_des = x, ddq_des
        self.q_rad, self.dq_rad_s = q, dq
        #: True acceleration at the new state [rad/s^2] (6,): the servo's demand plus the
        #: contact's effect found by ``aba`` over the last step.
        self.ddq_rad_s2 = ddq_des if fext is None else ddq_des + z[6]
