"""Payload identification from the wrist sensor, calibration poses, and the held-mass estimate.

Static identification: at rest, the raw reading (robot.backend convention: the wrench the
flange applies to the tool side, sensor frame) is ``bias + Y(0, -g_i) @ theta`` where ``g_i``
is gravity in the sensor frame at pose i and ``theta`` Pinocchio's dynamic parameters of the
load. At rest only the mass and first moment (m, m*c) enter, linearly, and the bias is
constant in the sensor frame, so N >= 4 poses give a linear least-squares problem in
10 unknowns (6 bias terms, m, m*c). Its regressor's condition number (columns scaled to unit
norm) says whether the orientations are spread enough; when they are not,
:class:`~robot.errors.IllConditionedError` is raised rather than a bad estimate returned.

The held-mass estimate turns the compensated wrench into the mass the robot currently carries,
so the behaviour layer can verify a grasp by weight and see a person take the load.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robot.backend import Backend
from robot.errors import BackendError, IllConditionedError, ParameterError
from robot.model import GRAVITY_M_S2, InertialParams, UR5eModel
from robot.trajectory import JointTrajectory, MotionLimits

#: Condition number (unit-norm columns) above which the pose set is refused.
MAX_CONDITION_NUMBER = 15.0
#: UR's estimate_payload needs at least this many poses.
MIN_POSES = 4


@dataclass(frozen=True)
class PayloadEstimate:
    """Identified load on the sensor and sensor bias.

    ``mass_kg`` [kg]; ``com_m`` (3,) centre of mass in the flange frame [m]; ``bias`` (6,)
    [N, Nm] in the sensor frame; ``residual_rms_n``: RMS force residual of the fit [N];
    ``condition_number``: of the column-scaled regressor [-].
    """

    mass_kg: float
    com_m: np.ndarray
    bias: np.ndarray
    residual_rms_n: float
    condition_number: float

    def to_inertial_params(self) -> InertialParams:
        """The estimate as a point mass at the centre of mass (static identification cannot
        see rotational inertia; its wrench is negligible at the slow accelerations used)."""
        if self.mass_kg <= 0.0:
            return InertialParams(0.0)
        c = self.com_m
        return InertialParams(self.mass_kg, (float(c[0]), float(c[1]), float(c[2])))


def static_regressor(model: UR5eModel, q_rad: np.ndarray) -> np.ndarray:
    """Return the (6N, 10) regressor mapping (bias (6), m, m*c (3)) to the raw wrenches at
    rest at the N poses ``q_rad`` (N, 6), sensor frame."""
    data = model.model.createData()
    gravity_base = np.array([0.0, 0.0, -GRAVITY_M_S2])
    blocks = []
    for q in np.asarray(q_rad, dtype=float):
        pin.framesForwardKinematics(model.model, data, q)
        gravity_sensor = data.oMf[model.sensor_frame_id].rotation.T @ gravity_base
        regressor = pin.bodyRegressor(
            pin.Motion.Zero(), pin.Motion(np.r_[-gravity_sensor, 0.0, 0.0, 0.0])
        )
        blocks.append(np.hstack((np.eye(6), regressor[:, :4])))
    return np.vstack(blocks)


def identify_payload(
    model: UR5eModel,
    q_rad: np.ndarray,
    wrench_sensor: np.ndarray,
    max_condition_number: float = MAX_CONDITION_NUMBER,
) -> PayloadEstimate:
    """Least-squares bias, mass and centre of mass from N >= 4 rest poses.

    ``q_rad`` (N, 6) joint angles [rad]; ``wrench_sensor`` (N, 6) the mean raw reading at
    each pose [N, Nm], sensor frame. Returns a :class:`PayloadEstimate`. Raises
    ParameterError for bad shapes and IllConditionedError when the orientations are too alike.
    """
    q = np.asarray(q_rad, dtype=float)
    w = np.asarray(wrench_sensor, dtype=float)
    if q.ndim != 2 or q.shape[1] != 6 or q.shape[0] < MIN_POSES:
        raise ParameterError("q_rad", q.shape, f"expected (N, 6) with N >= {MIN_POSES} poses")
    if w.shape != q.shape or not (np.all(np.isfinite(w)) and np.all(np.isfinite(q))):
        raise ParameterError("wrench_sensor", w.shape, f"expected {q.shape}, finite")
    regressor = static_regressor(model, q)
    scale = np.linalg.norm(regressor, axis=0)
    singular = np.linalg.svd(regressor / scale, compute_uv=False)
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0.0 else math.inf
    if condition > max_condition_number:
        spread = _largest_gravity_angle_deg(model, q)
        raise IllConditionedError(
            f"the {len(q)} calibration poses are too alike in orientation: condition number "
            f"{condition:.3g} > {max_condition_number:g} (largest angle between their gravity "
            f"directions {spread:.1f} deg); tilt and turn the wrist further between poses "
            f"(UR asks orientations to differ by more than pi/(2n) = "
            f"{math.degrees(math.pi / (2 * len(q))):.1f} deg)"
        )
    x, *_ = np.linalg.lstsq(regressor, w.reshape(-1), rcond=None)
    mass = float(x[6])
    com = x[7:10] / mass if mass > 1e-6 else np.zeros(3)
    residual = (w.reshape(-1) - regressor @ x).reshape(-1, 6)
    rms = float(np.sqrt(np.mean(np.sum(residual[:, :3] ** 2, axis=1))))
    return PayloadEstimate(mass, com, x[:6].copy(), rms, condition)


def _largest_gravity_angle_deg(model: UR5eModel, q_rad: np.ndarray) -> float:
    directions = []
    for q in q_rad:
        rotation = model.flange_pose(q).rotation
        directions.append(rotation.T @ np.array([0.0, 0.0, -1.0]))
    d = np.asarray(directions)
    cosines = np.clip(d @ d.T, -1.0, 1.0)
    return float(np.degrees(np.arccos(cosines.min())))


#: Home pose the calibration poses spread around: tool pointing down, in front of the base.
CALIBRATION_HOME_RAD = np.array([0.0, -1.9, 1.9, -1.57, -1.57, 0.0])


def calibration_poses(
    model: UR5eModel,
    n: int,
    home_rad: np.ndarray | None = None,
    min_flange_height_m: float = 0.15,
) -> np.ndarray:
    """Return ``n`` (n, 6) deterministic joint configurations [rad] for static identification.

    Around ``home_rad`` the wrist joints 4-6 (tilt up to +-1.3 rad, spin over a full turn)
    and the shoulder/elbow (+-0.3 rad) follow a golden-ratio (Kronecker) sequence so that the
    gravity directions seen by the sensor spread evenly; poses whose flange would drop below
    ``min_flange_height_m`` (base frame) are skipped. All lie within the joint limits.
    """
    if not isinstance(n, int) or n < MIN_POSES or n > 64:
        raise ParameterError("n", n, f"expected an integer number of poses in [{MIN_POSES}, 64]")
    home = CALIBRATION_HOME_RAD if home_rad is None else np.asarray(home_rad, dtype=float)
    amplitude = np.array([0.3, 0.3, 0.3, 1.3, 1.3, math.pi])
    # Irrational steps (fractional parts of k * alpha_j) give a low-discrepancy sequence.
    alphas = np.sqrt(np.array([2.0, 3.0, 5.0, 7.0, 11.0, 13.0]))
    poses: list[np.ndarray] = []
    k = 0
    while len(poses) < n and k < 50 * n:
        u = np.mod((k + 0.5) * alphas, 1.0) * 2.0 - 1.0
        k += 1
        q = np.clip(home + amplitude * u, model.q_min_rad, model.q_max_rad)
        if model.flange_pose(q).translation[2] < min_flange_height_m:
            continue
        poses.append(q)
    if len(poses) < n:
        raise ParameterError("home_rad", home.tolist(), "too few poses above the floor")
    return np.asarray(poses)


def move_to(backend: Backend, q_goal_rad: np.ndarray, limits: MotionLimits) -> int:
    """Drive ``backend`` to ``q_goal_rad`` [rad] along a Ruckig trajectory, one command per
    cycle from the measured position; return the number of cycles it took."""
    state = backend.read()
    trajectory = JointTrajectory(state.q_rad, limits, dt_s=backend.period_s)
    trajectory.set_target(q_goal_rad)
    cycles = 0
    while not trajectory.done:
        backend.command_joints(trajectory.step().q_rad)
        backend.sync()
        cycles += 1
    return cycles


def collect_static_samples(
    backend: Backend,
    poses_rad: np.ndarray,
    limits: MotionLimits | None = None,
    settle_s: float = 0.5,
    average_s: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Visit each pose, let the arm settle ``settle_s`` [s], average the raw reading over
    ``average_s`` [s]. Returns (measured q [rad] (N, 6), mean raw wrench (N, 6), sensor frame).

    ``progress``: optional callable ``progress(i, n)`` after each pose. Raises BackendError
    when the sensor reports a non-finite value while averaging.
    """
    limits = limits or MotionLimits()
    if not (math.isfinite(settle_s) and settle_s >= 0.0):
        raise ParameterError("settle_s", settle_s, "expected a time >= 0 s")
    if not (math.isfinite(average_s) and average_s > 0.0):
        raise ParameterError("average_s", average_s, "expected a time > 0 s")
    settle_cycles = round(settle_s / backend.period_s)
    average_cycles = max(1, round(average_s / backend.period_s))
    qs, wrenches = [], []
    poses = np.asarray(poses_rad, dtype=float)
    for i, pose in enumerate(poses):
        move_to(backend, pose, limits)
        for _ in range(settle_cycles):
            backend.command_joints(pose)
            backend.sync()
        q_sum, w_sum = np.zeros(6), np.zeros(6)
        for _ in range(average_cycles):
            backend.command_joints(pose)
            backend.sync()
            state = backend.read()
            if not np.all(np.isfinite(state.wrench_sensor)):
                raise BackendError(f"wrist sensor read {state.wrench_sensor} at pose {i}")
            q_sum += state.q_rad
            w_sum += state.wrench_sensor
        qs.append(q_sum / average_cycles)
        wrenches.append(w_sum / average_cycles)
        if progress is not None:
            progress(i + 1, len(poses))
    return np.asarray(qs), np.asarray(wrenches)


def calibrate_payload(
    backend: Backend,
    model: UR5eModel,
    n_poses: int = 8,
    limits: MotionLimits | None = None,
    settle_s: float = 0.5,
    average_s: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
) -> PayloadEstimate:
    """Move through :func:`calibration_poses` and identify bias, mass and centre of mass of
    everything on the sensor (gripper plus held object). Returns a :class:`PayloadEstimate`."""
    poses = calibration_poses(model, n_poses)
    q, wrench = collect_static_samples(backend, poses, limits, settle_s, average_s, progress)
    return identify_payload(model, q, wrench)


class HeldMassEstimator:
    """The mass the sensor currently carries [kg], from the compensated wrench.

    held = identified load mass - (upward contact force, base frame) / g, then a first-order
    low-pass of time constant ``time_constant_s``. A person lifting the object makes it fall
    toward the gripper's mass; after a release it settles at the gripper's mass (while the
    compensator still models the object) or zero (once it models the gripper alone).
    """

    def __init__(
        self,
        load_mass_kg: float,
        gripper_mass_kg: float = 0.0,
        time_constant_s: float = 0.05,
        dt_s: float = 0.002,
    ) -> None:
        for name, value in (("load_mass_kg", load_mass_kg), ("gripper_mass_kg", gripper_mass_kg)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ParameterError(name, value, "expected a finite mass >= 0 kg")
        if not (math.isfinite(time_constant_s) and time_constant_s >= dt_s > 0.0):
            raise ParameterError("time_constant_s", time_constant_s, "expected >= dt_s > 0")
        self.gripper_mass_kg = float(gripper_mass_kg)
        self._load_mass_kg = float(load_mass_kg)
        self._gain = dt_s / time_constant_s
        self._held_kg = float(load_mass_kg)

    @property
    def gain(self) -> float:
        """The low-pass filter's gain per update (``dt_s / time_constant_s``)."""
        return self._gain

    @property
    def held_mass_kg(self) -> float:
        """Filtered mass on the sensor (gripper included) [kg]."""
        return self._held_kg

    @property
    def object_mass_kg(self) -> float:
        """Filtered mass beyond the gripper's [kg] (what the gripper holds)."""
        return self._held_kg - self.gripper_mass_kg

    def set_load_mass(self, load_mass_kg: float) -> None:
        """The compensator's load changed (e.g. object released): use its mass from now on.

        The filtered value is physical (what the sensor carries), so it does not jump."""
        if not (math.isfinite(load_mass_kg) and load_mass_kg >= 0.0):
            raise ParameterError("load_mass_kg", load_mass_kg, "expected a finite mass >= 0 kg")
        self._load_mass_kg = float(load_mass_kg)

    def update(self, force_contact_base_n: np.ndarray) -> float:
        """Push this cycle's contact force [N] (3,) in the base frame (the person's force on
        the tool, z up); return the filtered held mass [kg]. A non-finite force is skipped."""
        upward_n = float(force_contact_base_n[2])
        if not math.isfinite(upward_n):
            return self._held_kg  # a faulty reading: keep the estimate, the fault is seen upstream
        instant = self._load_mass_kg - upward_n / GRAVITY_M_S2
        self._held_kg += self._gain * (instant - self._held_kg)
        return self._held_kg
