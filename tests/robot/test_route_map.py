"""What the compensation learns about the arm: the route's pose-dependent residual and the
sensor's mounting tilt, each from what a real arm gives (joints and raw wrench)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from robot.compensation import JointAccelerationEstimator, WristCompensator, mounting_tilt
from robot.errors import ParameterError
from robot.model import ROBOTIQ_2F85, UR5eModel
from robot.route_map import RouteMap, RouteMapLearner
from robot.sim import SensorParams, SimParams, SimUR5e
from robot.sim.errors import ErrorRanges
from robot.sim.errors.mounting import axis_angle_matrix
from robot.trajectory import JointTrajectory, MotionLimits

Q_HOME = np.array([0.0, -1.9, 1.9, -1.57, -1.57, 0.0])
Q_FAR = Q_HOME + np.array([0.8, 0.3, -0.4, 0.1, 0.0, 0.8])
SLOW = MotionLimits(0.5, 1.0, 5.0)
#: Only the cable (and the sensor's own noise): a pose-dependent residual to map.
CABLE_ONLY = ErrorRanges(
    tool_mass_error=0.0,
    tool_com_error_m=0.0,
    tool_inertia_error=0.0,
    object_size_m=(0.08, 0.08),
    mounting_deg=(0.0, 0.0),
    lowpass_hz=(1000.0, 1000.0),
    latency_s=(0.0, 0.0),
    cable_peak_n=(1.0, 1.0),
    cable_peak_nm=(0.05, 0.05),
    vibration_n_per_m_s2=(0.0, 0.0),
    ringing_gain=(0.0, 0.0),
    swing_kg=(0.0, 0.0),
)


def test_route_progress_and_interpolation() -> None:
    table = np.outer(np.linspace(0.0, 1.0, 5), np.arange(1.0, 7.0))
    route = RouteMap(Q_HOME, Q_FAR, table)
    assert route.progress(Q_HOME) == 0.0 and route.progress(Q_FAR) == 1.0
    middle = 0.5 * (Q_HOME + Q_FAR)
    assert route.progress(middle) == pytest.approx(0.5)
    assert np.allclose(route.at(middle), 0.5 * np.arange(1.0, 7.0))
    assert route.progress(Q_FAR + (Q_FAR - Q_HOME)) == 1.0  # beyond the end: held there
    with pytest.raises(ParameterError):
        RouteMap(Q_HOME, Q_HOME, table)


def _run(
    sim: SimUR5e, compensator: WristCompensator, learner: RouteMapLearner | None
) -> np.ndarray:
    """Out along the route and back; the compensated force (n, 3) of every cycle."""
    trajectory = JointTrajectory(sim.read().q_rad, SLOW)
    accel = JointAccelerationEstimator(dt_s=sim.period_s)
    forces = []
    for goal in (Q_FAR, Q_HOME):
        trajectory.set_target(goal)
        while not trajectory.done:
            sim.command_joints(trajectory.step().q_rad)
            sim.sync()
            s = sim.read()
            ddq = accel.update(s.dq_rad_s)
            c = compensator.update(s.q_rad, s.dq_rad_s, ddq, s.wrench_sensor)
            if learner is not None:
                learner.add(s.q_rad, s.wrench_sensor, compensator.last_load_wrench)
            forces.append(c.wrench_contact_sensor[:3])
    return np.array(forces)


def test_a_route_learned_empty_removes_the_cable_along_it() -> None:
    params = SimParams(error_ranges=CABLE_ONLY)
    sim = SimUR5e(params, ROBOTIQ_2F85, np.random.default_rng(3), Q_HOME)  # nothing held
    for _ in range(200):
        sim.sync()
    model = UR5eModel()
    compensator = WristCompensator(model, np.zeros(6), ROBOTIQ_2F85)
    for _ in range(100):  # zero at rest
        s = sim.read()
        compensator.update(s.q_rad, s.dq_rad_s, np.zeros(6), s.wrench_sensor)
        sim.sync()
    compensator.rezero()
    learner = RouteMapLearner(Q_HOME, Q_FAR)
    before = _run(sim, compensator, learner)
    compensator.set_route_map(learner.fit(compensator.bias))
    after = _run(sim, compensator, None)
    # Along the route the cable's pull (up to a newton) leaves the compensated force; what
    # remains is the sensor's noise (0.15 N per axis: 0.015 N in a 0.2 s mean, up to ~0.06 N
    # at the worst of 2,000 of them) and the map's own (~0.01 N).
    window = 100  # 0.2 s means: the noise averages out, the pose-dependent part does not
    kernel = np.ones(window) / window

    def slow(f: np.ndarray) -> float:
        means = np.array([np.convolve(f[:, i], kernel, mode="valid") for i in range(3)])
        return float(np.max(np.abs(means)))

    assert slow(before) > 0.15
    assert slow(after) < 0.1 and slow(after) < 0.4 * slow(before)


def test_the_tilt_of_a_rotated_weight_is_found_and_noise_is_not_a_tilt() -> None:
    gravity = np.array([0.1, -0.2, 1.0]) / np.linalg.norm([0.1, -0.2, 1.0])
    axis = np.cross(gravity, [1.0, 0.0, 0.0])
    axis /= np.linalg.norm(axis)
    mounting = axis_angle_matrix(axis, math.radians(1.5))  # sensor axes in the model's frame
    weight = 9.81 * mounting.T @ gravity  # what the sensor reports: the weight turned by R^T
    tilt = mounting_tilt(weight, gravity, weight_std_n=0.15, samples=50)
    assert tilt is not None and np.allclose(tilt, mounting, atol=1e-9)
    assert np.allclose(tilt @ weight, 9.81 * gravity)  # turned back onto the model's down
    noisy = 9.81 * gravity + np.array([0.01, -0.01, 0.0])  # within the noise of 50 samples
    assert mounting_tilt(noisy, gravity, weight_std_n=0.15, samples=50) is None


def test_learning_the_mounting_keeps_the_residual_continuous_and_models_the_turn() -> None:
    mounting = axis_angle_matrix(np.array([1.0, 0.0, 0.0]), math.radians(2.0))
    model = UR5eModel()
    compensator = WristCompensator(model, np.zeros(6), ROBOTIQ_2F85)
    q = np.array([0.3, -1.5, 1.2, -0.4, -1.0, 0.7])
    zeros = np.zeros(6)
    expected, _ = compensator.load_wrench_sensor(q, zeros, zeros)
    turned = np.concatenate((mounting.T @ expected[:3], mounting.T @ expected[3:]))
    before = compensator.update(q, zeros, zeros, turned).wrench_contact_sensor
    compensator.set_mounting(mounting, q)
    at_q = compensator.update(q, zeros, zeros, turned).wrench_contact_sensor
    assert np.allclose(at_q, before, atol=1e-12)  # no jump where it was learned
    assert np.allclose(compensator.mounting, mounting)
    # Elsewhere the turned reading is explained too: only the bias is left, as at q.
    q2 = q + np.array([0.0, 0.3, -0.2, 0.5, 0.4, 0.0])
    expected2, _ = compensator.load_wrench_sensor(q2, zeros, zeros)
    turned2 = np.concatenate((mounting.T @ expected2[:3], mounting.T @ expected2[3:]))
    assert np.allclose(
        compensator.update(q2, zeros, zeros, turned2).wrench_contact_sensor, at_q, atol=1e-9
    )


def test_with_a_mounting_error_and_nothing_learned_other_poses_show_it() -> None:
    """The counterpart: without the tilt the turned weight leaks into the residual."""
    params = SimParams(
        sensor=SensorParams(noise_std_n=0.0, noise_std_nm=0.0, bias_std_n=0.0, bias_std_nm=0.0),
        error_ranges=dataclasses.replace(
            CABLE_ONLY, cable_peak_n=(0.0, 0.0), cable_peak_nm=(0.0, 0.0), mounting_deg=(2.0, 2.0)
        ),
    )
    sim = SimUR5e(params, ROBOTIQ_2F85, np.random.default_rng(4), Q_HOME)
    sim.sync()
    compensator = WristCompensator(UR5eModel(), np.zeros(6), ROBOTIQ_2F85)
    s = sim.read()
    residual = compensator.update(
        s.q_rad, s.dq_rad_s, np.zeros(6), s.wrench_sensor
    ).wrench_contact_sensor
    weight = ROBOTIQ_2F85.mass_kg * 9.81
    assert (
        0.5 * weight * math.radians(2.0)
        < np.linalg.norm(residual[:3])
        <= weight * math.radians(2.0) + 1e-6
    )
