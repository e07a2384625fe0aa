"""Static payload identification, calibration poses and the held-mass estimate, on the sim."""

from __future__ import annotations

import numpy as np
import pytest

from robot.backend import GripperState
from robot.compensation import WristCompensator
from robot.errors import IllConditionedError, ParameterError
from robot.identification import (
    MAX_CONDITION_NUMBER,
    HeldMassEstimator,
    PayloadEstimate,
    calibrate_payload,
    calibration_poses,
    identify_payload,
    static_regressor,
)
from robot.model import GRAVITY_M_S2, ROBOTIQ_2F85, InertialParams, UR5eModel
from robot.sim import SimParams, SimUR5e
from robot.trajectory import MotionLimits

OBJECT = InertialParams(0.6, (0.012, -0.008, 0.16), (6e-4, 6e-4, 4e-4, 0.0, 0.0, 0.0))
Q_HOME = np.array([0.0, -1.9, 1.9, -1.57, -1.57, 0.0])
FAST = MotionLimits(1.0, 2.0, 10.0)


def _grasping_sim(seed: int, payload: InertialParams = OBJECT) -> SimUR5e:
    sim = SimUR5e(SimParams(), payload, np.random.default_rng(seed), Q_HOME)
    sim.set_gripper(True)
    while sim.read().gripper is not GripperState.CLOSED:
        sim.command_joints(Q_HOME)
        sim.sync()
    assert sim.truth.object_attached
    return sim


@pytest.fixture(scope="module")
def model() -> UR5eModel:
    return UR5eModel()


@pytest.fixture(scope="module")
def calibrated(model: UR5eModel) -> tuple[SimUR5e, PayloadEstimate]:
    sim = _grasping_sim(11)
    estimate = calibrate_payload(sim, model, 8, FAST, settle_s=0.3, average_s=0.5)
    return sim, estimate


def test_identification_recovers_the_simulated_payload(
    calibrated: tuple[SimUR5e, PayloadEstimate],
) -> None:
    sim, estimate = calibrated
    true_load = sim.truth.tool.combined(sim.truth.payload)
    assert abs(estimate.mass_kg - true_load.mass_kg) < max(0.01 * OBJECT.mass_kg, 0.010)
    assert np.linalg.norm(estimate.com_m - np.array(true_load.com_m)) < 0.003
    assert np.all(np.abs(estimate.bias[:3] - sim.truth.bias_sensor[:3]) < 0.3)
    assert estimate.condition_number < MAX_CONDITION_NUMBER


def test_poses_too_alike_raise_a_clear_error(model: UR5eModel) -> None:
    q = np.array([Q_HOME + np.array([0.0, 0.0, 0.0, 0.01 * i, 0.0, 0.0]) for i in range(6)])
    wrench = np.zeros((6, 6))
    with pytest.raises(IllConditionedError, match=r"condition number .* tilt and turn the wrist"):
        identify_payload(model, q, wrench)


def test_too_few_poses_or_bad_shapes_name_the_argument(model: UR5eModel) -> None:
    q = calibration_poses(model, 4)
    with pytest.raises(ParameterError, match="q_rad"):
        identify_payload(model, q[:3], np.zeros((3, 6)))
    with pytest.raises(ParameterError, match="wrench_sensor"):
        identify_payload(model, q, np.zeros((4, 5)))
    with pytest.raises(ParameterError, match="wrench_sensor"):
        identify_payload(model, q, np.full((4, 6), np.nan))
    with pytest.raises(ParameterError, match="n"):
        calibration_poses(model, 3)


def test_calibration_poses_are_deterministic_spread_and_within_limits(model: UR5eModel) -> None:
    for n in (4, 8, 12):
        poses = calibration_poses(model, n)
        assert poses.shape == (n, 6)
        np.testing.assert_array_equal(poses, calibration_poses(model, n))
        assert np.all(poses >= model.q_min_rad) and np.all(poses <= model.q_max_rad)
        assert all(model.flange_pose(q).translation[2] >= 0.15 for q in poses)
        regressor = static_regressor(model, poses)
        singular = np.linalg.svd(regressor / np.linalg.norm(regressor, axis=0), compute_uv=False)
        assert singular[0] / singular[-1] < MAX_CONDITION_NUMBER


def _upward_force_sensor(sim: SimUR5e, model: UR5eModel, force_n: float) -> np.ndarray:
    rotation = model.flange_pose(sim.read().q_rad).rotation
    return rotation.T @ np.array([0.0, 0.0, force_n])


def test_held_mass_falls_as_an_upward_force_grows(
    calibrated: tuple[SimUR5e, PayloadEstimate], model: UR5eModel
) -> None:
    sim, estimate = calibrated
    load = estimate.to_inertial_params()
    compensator = WristCompensator(model, estimate.bias, load)
    held = HeldMassEstimator(load.mass_kg, gripper_mass_kg=ROBOTIQ_2F85.mass_kg)
    q_rest = sim.read().q_rad.copy()
    grasp_point = np.array([[0.0, 0.0, 0.16]])
    masses = []
    for force_n in np.linspace(0.0, OBJECT.mass_kg * GRAVITY_M_S2, 5):
        sim.apply_contact(_upward_force_sensor(sim, model, force_n)[None, :], grasp_point)
        for _ in range(150):  # 0.3 s: six filter time constants
            sim.command_joints(q_rest)
            sim.sync()
            s = sim.read()
            contact = compensator.update(s.q_rad, s.dq_rad_s, np.zeros(6), s.wrench_sensor)
            held.update(contact.wrench_base[:3])
        masses.append(held.object_mass_kg)
    sim.clear_contact()
    assert np.all(np.diff(masses) < 0.0)
    assert masses[0] == pytest.approx(OBJECT.mass_kg, abs=0.05)
    assert masses[-1] == pytest.approx(0.0, abs=0.05)  # the person carries all of it


def test_held_mass_rejects_bad_masses() -> None:
    with pytest.raises(ParameterError, match="load_mass_kg"):
        HeldMassEstimator(-1.0)
    with pytest.raises(ParameterError, match="time_constant_s"):
        HeldMassEstimator(1.0, time_constant_s=0.0)
    estimator = HeldMassEstimator(1.5, gripper_mass_kg=0.9)
    with pytest.raises(ParameterError, match="load_mass_kg"):
        estimator.set_load_mass(float("nan"))
