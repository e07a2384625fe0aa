"""Wrist-sensor compensation: what is left of the raw reading once the robot's own wrench is gone.

The wrist sensor reads (robot.backend convention) the wrench the flange applies to the tool side,
at the sensor origin, in sensor axes. Without contact that is the bias plus the wrench needed to
hold and move the load (gripper, and the held object if any):

    raw = bias + Y(v, a - g) @ load.to_vector() - contact

where ``Y`` is Pinocchio's body regressor at the sensor frame's spatial velocity ``v`` and
acceleration ``a`` (both in the sensor frame, from q, dq, ddq) and ``g`` is gravity in the sensor
frame. **Sign convention**: :class:`ContactWrench` is the wrench the person (or anything else)
applies *to the tool*, reduced to the sensor origin: pushing the tool up gives a positive base z
force; a person taking the weight of the object gives an upward force equal to that weight.

Bias: identified at calibration; :meth:`WristCompensator.rezero` folds the mean residual of a
short recent window into it when the caller knows contact is absent. Between re-zeros a slow
exponential tracker (time constant ``drift_time_constant_s``, default 5 s) follows the residual,
but only on cycles the caller flags ``contact_free``; its lag behind a drift of rate r is r * tau
(0.05 N at 0.01 N/s), its noise a few thousandths of the sensor's white noise.

Learned corrections (each switched by :class:`CompensationSettings`; docs/robot-model.md,
"What the compensation learns", gives their figures): the sensor's mounting tilt from the
grasped object's weight (:func:`mounting_tilt`, :meth:`WristCompensator.set_mounting`); the
route's pose-dependent residual mapped during a start-up run with nothing held
(:mod:`robot.route_map`, :meth:`WristCompensator.set_route_map`).

Acceleration: the inertial term needs the joint accelerations the arm actually has. The loop
should use :class:`JointAccelerationEstimator` on the measured joint velocities (backward
difference, 50 Hz low-pass, about 4.5 ms of lag), not the commanded trajectory's acceleration:
the servo follows the command about 34 ms late, and that lag shows as residual force during
motion (docs/compensation.md compares them).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from scipy import signal

from robot.errors import ParameterError
from robot.model import InertialParams, UR5eModel
from robot.route_map import RouteMap

_ZERO6 = np.zeros(6)
_ZERO6.setflags(write=False)


@dataclass(frozen=True)
class CompensationSettings:
    """How the compensator runs.

    ``inertial_term``: subtract the load's inertial wrench (off only for comparisons);
    ``drift_time_constant_s``: time constant of the contact-free bias tracker [s], 0 = off;
    ``rezero_window_s``: length of the window :meth:`WristCompensator.rezero` averages [s];
    ``dt_s``: the control period [s].

    What the controller learns about the arm's errors (docs/robot-model.md):
    ``mounting_tilt``: at the grasp, the sensor's tilt from the object's weight
    (:func:`mounting_tilt`); ``route_map``: a start-up run along the route with nothing held
    maps the pose-dependent residual (:mod:`robot.route_map`; the run adds about 6 s to
    the start at the shipped speeds).
    """

    inertial_term: bool = True
    drift_time_constant_s: float = 5.0
    rezero_window_s: float = 0.2
    dt_s: float = 0.002
    mounting_tilt: bool = True
    route_map: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt_s) and 0.0 < self.dt_s <= 0.1):
            raise ParameterError("dt_s", self.dt_s, "expected a control period in (0, 0.1] s")
        tau = self.drift_time_constant_s
        if not math.isfinite(tau) or (tau != 0.0 and tau < 10.0 * self.dt_s):
            raise ParameterError(
                "drift_time_constant_s", tau, "expected 0 (off) or at least 10 control periods"
            )
        window = self.rezero_window_s
        if not (math.isfinite(window) and self.dt_s <= window <= 10.0):
            raise ParameterError("rezero_window_s", window, "expected one period .. 10 s")


class ContactWrench(NamedTuple):
    """The compensated wrench: what the person applies to the tool, at the sensor origin.

    ``wrench_contact_sensor``: [fx, fy, fz (N), tx, ty, tz (Nm)] in sensor axes;
    ``force_contact_base_n``: its force (3,) in base axes; ``force_norm_n``: |force| [N];
    ``rotation_base_sensor``: the sensor's orientation in the base frame (3, 3) that rotates
    one into the other (robot.model names the frames).
    """

    wrench_contact_sensor: np.ndarray
    force_contact_base_n: np.ndarray
    force_norm_n: float
    rotation_base_sensor: np.ndarray

    @property
    def wrench_base(self) -> np.ndarray:
        """The same wrench in base axes (rotated, same reference point) (6,) [N, Nm]."""
        torque = self.rotation_base_sensor.dot(self.wrench_contact_sensor[3:])
        return np.concatenate((self.force_contact_base_n, torque))


class WristCompensator:
    """Removes bias, load gravity and load inertia from raw wrist readings, every cycle.

    ``bias`` (6,) is in the sensor frame [N, Nm]; ``load`` is everything the sensor carries
    (gripper plus held object), in the flange frame, from identification: never the
    simulator's truth.
    """

    def __init__(
        self,
        model: UR5eModel,
        bias: np.ndarray,
        load: InertialParams,
        settings: CompensationSettings | None = None,
    ) -> None:
        self.settings = settings or CompensationSettings()
        self._model = model.model
        self._data = model.model.createData()
        self._fid = model.sensor_frame_id
        b = np.asarray(bias, dtype=float)
        if b.shape != (6,) or not np.all(np.isfinite(b)):
            raise ParameterError("bias", bias, "expected 6 finite numbers [N, Nm]")
        self._bias = b.copy()
        self._load = load
        self._theta = load.to_vector()
        #: The sensor's pose (base frame) at the last call's joint angles.
        self.sensor_position_base_m = np.zeros(3)
        self.rotation_base_sensor = np.eye(3)
        window = max(1, round(self.settings.rezero_window_s / self.settings.dt_s))
        self._recent: deque[np.ndarray] = deque(maxlen=window)
        tau = self.settings.drift_time_constant_s
        self._drift_gain = 0.0 if tau == 0.0 else self.settings.dt_s / tau
        #: The model's load wrench [N, Nm] (6,) of the last call, sensor frame, before the
        #: learned corrections (what a route map is learned against).
        self.last_load_wrench = np.zeros(6)
        self._mounting: np.ndarray | None = None  # (6, 6) model axes -> the sensor's axes
        self._route_map: RouteMap | None = None

    @property
    def bias(self) -> np.ndarray:
        """The current bias estimate [N, Nm] (6,), sensor frame (a copy)."""
        return self._bias.copy()

    @property
    def load(self) -> InertialParams:
        """The load the compensator removes (gripper plus held object)."""
        return self._load

    def set_load(self, load: InertialParams) -> None:
        """Switch the load model, e.g. to the gripper alone once the object is released."""
        self._load = load
        self._theta = load.to_vector()
        self._recent.clear()  # readings under the old model say nothing about the bias

    @property
    def mounting(self) -> np.ndarray:
        """The sensor's axes in the model's sensor frame (3, 3) as learned (identity before)."""
        return np.eye(3) if self._mounting is None else self._mounting[:3, :3].T.copy()

    @property
    def route_map(self) -> RouteMap | None:
        """The route's learned pose-dependent residual, if any."""
        return self._route_map

    def set_mounting(self, rotation: np.ndarray, q_rad: np.ndarray) -> None:
        """Take the sensor's axes to be ``rotation`` (3, 3) in the model's sensor frame from
        now on. The bias absorbs the change of the modelled static wrench at ``q_rad`` (the
        arm at rest there), so the residual does not jump."""
        r = np.asarray(rotation, dtype=float)
        if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-9):
            raise ParameterError("rotation", r.shape, "expected a rotation matrix (3, 3)")
        before = self._corrected(self._static_load(q_rad), q_rad)
        m = np.zeros((6, 6))
        m[:3, :3] = m[3:, 3:] = r.T
        self._mounting = m
        self._bias = self._bias + before - self._corrected(self._static_load(q_rad), q_rad)
        self._recent.clear()

    def set_route_map(self, route_map: RouteMap | None) -> None:
        """Add ``route_map``'s residual to the expected reading from now on (None: none)."""
        self._route_map = route_map
        self._recent.clear()

    def _static_load(self, q_rad: np.ndarray) -> np.ndarray:
        zeros = np.zeros(6)
        return self.load_wrench_sensor(np.asarray(q_rad, dtype=float), zeros, zeros)[0]

    def _corrected(self, load_wrench: np.ndarray, q_rad: np.ndarray) -> np.ndarray:
        """The expected reading less the bias: the model's load wrench in the sensor's axes,
        plus the route's residual."""
        if self._mounting is not None:
            load_wrench = self._mounting.dot(load_wrench)
        if self._route_map is not None:
            load_wrench = load_wrench + self._route_map.at(q_rad)
        return load_wrench

    def load_wrench_sensor(
        self, q_rad: np.ndarray, dq_rad_s: np.ndarray, ddq_rad_s2: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return (wrench [N, Nm] (6,) the flange applies to hold and move the load, in the
        sensor frame; the sensor's orientation in the base frame (3, 3))."""
        model, data, fid = self._model, self._data, self._fid
        # RNEA's forward pass gives the sensor frame's velocity and its acceleration minus the
        # model's gravity (``a_gf``) and the frame's body regressor is built from them: two
        # calls instead of forward kinematics with velocity and acceleration, two frame
        # queries and gravity added by hand (7 instead of 12 us). RNEA leaves the world
        # placements alone: the zeroth-order forward kinematics gives the sensor's pose.
        if self.settings.inertial_term:
            pin.rnea(model, data, q_rad, dq_rad_s, ddq_rad_s2)
        else:
            pin.rnea(model, data, q_rad, _ZERO6, _ZERO6)  # at rest: gravity only
        load_wrench = pin.frameBodyRegressor(model, data, fid).dot(self._theta)
        pin.forwardKinematics(model, data, q_rad)
        placement = pin.updateFramePlacement(model, data, fid)  # a copy, not a view
        self.sensor_position_base_m = placement.translation
        self.rotation_base_sensor = rotation = placement.rotation
        return load_wrench, rotation

    def update(
        self,
        q_rad: np.ndarray,
        dq_rad_s: np.ndarray,
        ddq_rad_s2: np.ndarray,
        wrench_raw_sensor: np.ndarray,
        contact_free: bool = False,
    ) -> ContactWrench:
        """Return this cycle's :class:`ContactWrench` from the raw reading ``wrench_raw_sensor``.

        ``contact_free``: the caller knows nothing touches the tool now; the residual then
        feeds the drift tracker (never set it while a person may be touching). A non-finite
        reading gives a non-finite contact wrench and leaves the bias untouched. After the
        call, ``sensor_position_base_m`` (3,) [m] and ``rotation_base_sensor`` (3, 3) are the
        sensor's pose in the base frame at ``q_rad``.
        """
        load_wrench, rotation = self.load_wrench_sensor(q_rad, dq_rad_s, ddq_rad_s2)
        self.last_load_wrench = load_wrench
        if self._mounting is not None or self._route_map is not None:
            load_wrench = self._corrected(load_wrench, q_rad)
        unloaded = np.subtract(wrench_raw_sensor, load_wrench)  # bias + noise - contact
        residual = unloaded - self._bias
        # A sum of six floats is finite only if each is (short of 1e308, itself a fault).
        finite = math.isfinite(sum(unloaded.tolist()))
        if finite:  # a NaN reading passes through as NaN but never reaches the bias
            self._recent.append(unloaded)
            if contact_free and self._drift_gain > 0.0:
                step = self._drift_gain * residual
                self._bias += step
                residual -= step
        contact = -residual
        force = contact[:3]
        f = force.tolist()
        return ContactWrench(contact, rotation.dot(force), math.hypot(f[0], f[1], f[2]), rotation)

    def rezero(self) -> np.ndarray:
        """Fold the mean residual of the recent window into the bias; return the change (6,).

        Call only when contact has been absent for the whole window (``rezero_window_s``).
        Raises ParameterError when no reading has arrived since the last load change.
        """
        if not self._recent:
            raise ParameterError("rezero", 0, "no readings in the window yet")
        new_bias = np.mean(np.asarray(self._recent), axis=0)
        shift = new_bias - self._bias
        self._bias = new_bias
        self._recent.clear()
        return shift


def mounting_tilt(
    weight_sensor_n: np.ndarray,
    gravity_dir_sensor: np.ndarray,
    weight_std_n: float,
    samples: int,
    min_sigmas: float = 4.0,
) -> np.ndarray | None:
    """The sensor's tilt (3, 3: its axes in the model's sensor frame) from a weight at rest.

    ``weight_sensor_n`` (3,): the mean force a held object adds to the reading's
    compensated "contact" (its weight as the sensor reports it: downwards, sensor axes);
    ``gravity_dir_sensor`` (3,): where the model says down is, in the model's sensor frame;
    ``weight_std_n``: the per-axis std of the samples averaged, ``samples`` of them. A sensor
    mounted turned by ``R`` reports the weight turned by ``R^T``: the smallest rotation
    between the two directions is ``R`` less its turn about the vertical, which no single
    orientation shows and which does not matter while the orientation stays (transport and
    presenting keep the gripper down). Returns None when the angle is within ``min_sigmas``
    standard errors of the weight's direction (noise, not mounting: nothing to learn).
    """
    w = np.asarray(weight_sensor_n, dtype=float)
    g = np.asarray(gravity_dir_sensor, dtype=float)
    wn, gn = float(np.linalg.norm(w)), float(np.linalg.norm(g))
    if not (wn > 0.0 and gn > 0.0 and samples > 0 and math.isfinite(weight_std_n)):
        return None
    measured, expected = w / wn, g / gn
    # measured = R^T expected, i.e. R turns the measured direction onto the expected one:
    # the smallest such rotation is about their cross product, by the angle between them.
    axis = np.cross(measured, expected)
    sin_angle = float(np.linalg.norm(axis))
    angle = math.atan2(sin_angle, float(measured @ expected))
    if angle <= min_sigmas * weight_std_n / (math.sqrt(samples) * wn) or sin_angle < 1e-12:
        return None
    k = axis / sin_angle
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * skew + (1.0 - math.cos(angle)) * (skew @ skew)


class JointAccelerationEstimator:
    """Causal joint-acceleration estimate [rad/s^2] from measured joint velocities.

    Backward difference of the velocity, then a second-order Butterworth low-pass filter
    (``cutoff_hz``, designed with scipy) run sample by sample in direct form II transposed
    (the same filter as ``scipy.signal.lfilter``; a test compares them), in plain Python
    floats: six joints' worth of a biquad is ~4 us that way, against ~8 us of small numpy
    operations.
    """

    def __init__(self, dt_s: float = 0.002, cutoff_hz: float = 50.0, n_joints: int = 6) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ParameterError("dt_s", dt_s, "expected a period > 0 s")
        nyquist = 0.5 / dt_s
        if not (math.isfinite(cutoff_hz) and 0.0 < cutoff_hz < nyquist):
            raise ParameterError("cutoff_hz", cutoff_hz, f"expected 0 < cutoff < {nyquist} Hz")
        b, a = signal.butter(2, cutoff_hz, fs=1.0 / dt_s)
        b, a = b / a[0], a / a[0]
        self.dt_s = float(dt_s)
        self._rate_hz = 1.0 / self.dt_s
        self._b = (float(b[0]), float(b[1]), float(b[2]))
        self._a = (float(a[1]), float(a[2]))
        self._n = int(n_joints)
        self._z0 = [0.0] * self._n  # the filter's two states per joint
        self._z1 = [0.0] * self._n
        self._last_dq: list[float] | None = None

    def update(self, dq_rad_s: np.ndarray) -> np.ndarray:
        """Push this cycle's measured velocity [rad/s]; return the filtered acceleration."""
        dq = np.asarray(dq_rad_s, dtype=float).reshape(-1).tolist()
        if len(dq) != self._n:
            raise ParameterError("dq_rad_s", len(dq), f"expected {self._n} joint velocities")
        last, rate = self._last_dq, self._rate_hz
        self._last_dq = dq
        b0, b1, b2 = self._b
        a1, a2 = self._a
        z0, z1 = self._z0, self._z1
        out = [0.0] * self._n
        for j in range(self._n):
            u = (dq[j] - last[j]) * rate if last is not None else 0.0
            y = b0 * u + z0[j]
            z0[j] = b1 * u - a1 * y + z1[j]
            z1[j] = b2 * u - a2 * y
            out[j] = y
        return np.array(out)
