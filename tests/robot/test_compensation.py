"""Compensation of the wrist reading on the simulated UR5e: gravity, inertia, bias, load switch."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from robot.backend import GripperState
from robot.compensation import (
    CompensationSettings,
    JointAccelerationEstimator,
    WristCompensator,
)
from robot.errors import ParameterError
from robot.identification import PayloadEstimate, calibrate_payload, calibration_poses, move_to
from robot.model import GRAVITY_M_S2, ROBOTIQ_2F85, InertialParams, UR5eModel
from robot.sim import SensorParams, SimParams, SimUR5e
from robot.trajectory import JointTrajectory, MotionLimits

OBJECT = InertialParams(1.5, (-0.01, 0.015, 0.15), (1e-3, 1e-3, 6e-4, 0.0, 0.0, 0.0))
Q_HOME = np.array([0.0, -1.9, 1.9, -1.57, -1.57, 0.0])
FAST = MotionLimits(1.0, 2.0, 10.0)
#: The compensator's arithmetic is checked against the simulator's rigid-body wrench: bias,
#: drift and noise only, no error model (tests/robot/test_sim_sensor_errors.py has those).
IDEAL = SimParams(sensor=SensorParams(errors="ideal"))


def _grasping_sim(seed: int, params: SimParams | None = None) -> SimUR5e:
    sim = SimUR5e(params or IDEAL, OBJECT, np.random.default_rng(seed), Q_HOME)
    sim.set_gripper(True)
    while sim.read().gripper is not GripperState.CLOSED:
        sim.command_joints(Q_HOME)
        sim.sync()
    return sim


@pytest.fixture(scope="module")
def model() -> UR5eModel:
    return UR5eModel()


@pytest.fixture(scope="module")
def calibrated(model: UR5eModel) -> tuple[SimUR5e, PayloadEstimate]:
    sim = _grasping_sim(5)
    return sim, calibrate_payload(sim, model, 8, FAST, settle_s=0.3, average_s=0.5)


def _rest_mean_force(
    sim: SimUR5e, compensator: WristCompensator, cycles: int, contact_free: bool = False
) -> np.ndarray:
    q = sim.read().q_rad.copy()
    forces = []
    for _ in range(cycles):
        sim.command_joints(q)
        sim.sync()
        s = sim.read()
        c = compensator.update(s.q_rad, s.dq_rad_s, np.zeros(6), s.wrench_sensor, contact_free)
        forces.append(c.wrench_contact_sensor[:3])
    return np.mean(forces, axis=0)


def test_gravity_is_removed_in_every_pose(
    calibrated: tuple[SimUR5e, PayloadEstimate], model: UR5eModel
) -> None:
    sim, estimate = calibrated
    compensator = WristCompensator(model, estimate.bias, estimate.to_inertial_params())
    # Poses other than the calibration ones: the next ones of the same spread sequence.
    for pose in calibration_poses(model, 12)[8:]:
        move_to(sim, pose, FAST)
        raw = sim.read().wrench_sensor[:3]
        residual = _rest_mean_force(sim, compensator, 100)
        assert np.linalg.norm(raw) > 15.0  # 2.4 kg hang on the sensor
        assert np.all(np.abs(residual) < 0.3)


def _motion_residuals(sim: SimUR5e, compensator: WristCompensator, goal: np.ndarray) -> np.ndarray:
    trajectory = JointTrajectory(sim.read().q_rad, FAST)
    trajectory.set_target(goal)
    estimator = JointAccelerationEstimator(cutoff_hz=100.0)
    forces = []
    while not trajectory.done:
        sim.command_joints(trajectory.step().q_rad)
        sim.sync()
        s = sim.read()
        ddq = estimator.update(s.dq_rad_s)
        forces.append(
            compensator.update(s.q_rad, s.dq_rad_s, ddq, s.wrench_sensor).wrench_contact_sensor
        )
    return np.asarray(forces)[:, :3]


def test_inertial_term_is_removed_during_motion(
    calibrated: tuple[SimUR5e, PayloadEstimate], model: UR5eModel
) -> None:
    sim, estimate = calibrated
    load = estimate.to_inertial_params()
    move_to(sim, Q_HOME, FAST)
    goal = Q_HOME + np.array([1.2, 0.5, -0.6, 0.9, 0.8, 1.0])
    with_term = _motion_residuals(sim, WristCompensator(model, estimate.bias, load), goal)
    move_to(sim, Q_HOME, FAST)
    off = CompensationSettings(inertial_term=False)
    without = _motion_residuals(sim, WristCompensator(model, estimate.bias, load, off), goal)

    def worst_smoothed(forces: np.ndarray) -> float:  # 50 ms moving average hides the noise
        kernel = np.ones(25) / 25
        return max(np.max(np.abs(np.convolve(f, kernel, "valid"))) for f in forces.T)

    assert worst_smoothed(with_term) < 0.3
    assert worst_smoothed(without) > 1.0


def test_contact_wrench_is_what_the_person_applies(
    calibrated: tuple[SimUR5e, PayloadEstimate], model: UR5eModel
) -> None:
    sim, estimate = calibrated
    compensator = WristCompensator(model, estimate.bias, estimate.to_inertial_params())
    force_sensor = np.array([3.0, -2.0, 5.0])
    point_sensor = np.array([0.0, 0.02, 0.15])
    sim.apply_contact(force_sensor[None, :], point_sensor[None, :])
    _rest_mean_force(sim, compensator, 50)  # let the servo settle against the push
    q = sim.read().q_rad.copy()
    wrenches = []
    for _ in range(100):
        sim.command_joints(q)
        sim.sync()
        s = sim.read()
        wrenches.append(compensator.update(s.q_rad, s.dq_rad_s, np.zeros(6), s.wrench_sensor))
    sim.clear_contact()
    sensor = np.mean([w.wrench_contact_sensor for w in wrenches], axis=0)
    base = np.mean([w.wrench_base for w in wrenches], axis=0)
    np.testing.assert_allclose(sensor[:3], force_sensor, atol=0.3)
    np.testing.assert_allclose(sensor[3:], np.cross(point_sensor, force_sensor), atol=0.05)
    rotation = model.flange_pose(q).rotation
    np.testing.assert_allclose(base[:3], rotation @ force_sensor, atol=0.3)


def test_drift_tracking_keeps_the_bias_error_small_over_60_s(model: UR5eModel) -> None:
    sim = _grasping_sim(21)
    true_load = ROBOTIQ_2F85.combined(OBJECT)
    compensator = WristCompensator(model, sim.truth.bias_sensor.copy(), true_load)
    _rest_mean_force(sim, compensator, 30_000, contact_free=True)  # 60 s
    error = compensator.bias - sim.truth.bias_sensor
    assert np.all(np.abs(error[:3]) < 0.3)


def test_rezero_folds_a_bias_step_into_the_bias(model: UR5eModel) -> None:
    sim = _grasping_sim(22)
    true_load = ROBOTIQ_2F85.combined(OBJECT)
    settings = CompensationSettings(drift_time_constant_s=0.0)
    compensator = WristCompensator(model, sim.truth.bias_sensor.copy(), true_load, settings)
    sim.inject_sensor_fault("bias_jump", float("inf"), magnitude=2.0)
    assert np.all(np.abs(_rest_mean_force(sim, compensator, 100) + 2.0) < 0.3)
    shift = compensator.rezero()
    np.testing.assert_allclose(shift[:3], 2.0, atol=0.1)
    assert np.all(np.abs(_rest_mean_force(sim, compensator, 100)) < 0.3)


def test_a_nan_reading_never_reaches_the_bias(model: UR5eModel) -> None:
    compensator = WristCompensator(model, np.ones(6), ROBOTIQ_2F85)
    contact = compensator.update(Q_HOME, np.zeros(6), np.zeros(6), np.full(6, np.nan), True)
    assert np.all(np.isnan(contact.wrench_contact_sensor))
    np.testing.assert_array_equal(compensator.bias, np.ones(6))
    with pytest.raises(ParameterError, match="rezero"):
        compensator.rezero()  # nothing valid in the window


def test_switching_the_load_after_release(model: UR5eModel) -> None:
    sim = _grasping_sim(23)
    compensator = WristCompensator(
        model, sim.truth.bias_sensor.copy(), ROBOTIQ_2F85.combined(OBJECT)
    )
    sim.set_gripper(False)
    while sim.read().gripper is not GripperState.OPEN:
        sim.command_joints(Q_HOME)
        sim.sync()
    assert not sim.truth.object_attached
    # Still modelling the object: its missing weight looks like a person lifting it.
    rotation = model.flange_pose(sim.read().q_rad).rotation
    lifted = rotation @ _rest_mean_force(sim, compensator, 100)
    assert lifted[2] == pytest.approx(OBJECT.mass_kg * GRAVITY_M_S2, abs=0.3)
    compensator.set_load(ROBOTIQ_2F85)
    assert np.all(np.abs(_rest_mean_force(sim, compensator, 100)) < 0.3)


def test_acceleration_estimator_follows_a_velocity_ramp() -> None:
    estimator = JointAccelerationEstimator(dt_s=0.002, cutoff_hz=20.0)
    accel = np.array([1.0, -2.0, 0.5, 0.0, 3.0, -1.0])
    out = np.zeros(6)
    for k in range(200):
        out = estimator.update(accel * k * 0.002)
    np.testing.assert_allclose(out, accel, rtol=1e-6)


def test_acceleration_estimator_is_scipys_butterworth_on_the_backward_difference() -> None:
    dt_s = 0.002
    rng = np.random.default_rng(5)
    dq = np.cumsum(rng.normal(scale=0.01, size=(400, 6)), axis=0)
    estimator = JointAccelerationEstimator(dt_s=dt_s, cutoff_hz=50.0)
    ours = np.array([estimator.update(v) for v in dq])
    b, a = signal.butter(2, 50.0, fs=1.0 / dt_s)
    difference = np.vstack([np.zeros((1, 6)), np.diff(dq, axis=0) / dt_s])
    np.testing.assert_allclose(ours, signal.lfilter(b, a, difference, axis=0), atol=1e-9)


def test_bad_settings_and_bias_are_refused(model: UR5eModel) -> None:
    with pytest.raises(ParameterError, match="drift_time_constant_s"):
        CompensationSettings(drift_time_constant_s=0.001)
    with pytest.raises(ParameterError, match="rezero_window_s"):
        CompensationSettings(rezero_window_s=0.0)
    with pytest.raises(ParameterError, match="bias"):
        WristCompensator(model, np.zeros(5), ROBOTIQ_2F85)
    with pytest.raises(ParameterError, match="cutoff_hz"):
        JointAccelerationEstimator(cutoff_hz=400.0)
    compensator = WristCompensator(model, np.zeros(6), ROBOTIQ_2F85)
    with pytest.raises(ParameterError, match="rezero"):
        compensator.rezero()
