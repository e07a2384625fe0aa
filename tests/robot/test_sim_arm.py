"""The simulated arm: servo lag, limits, and what motion and contact do to the wrist reading."""

from __future__ import annotations

import numpy as np
import pytest

from robot.backend import Backend
from robot.errors import BackendError, ParameterError
from robot.model import ROBOTIQ_2F85, InertialParams, dh_forward_kinematics
from robot.sim import ArmParams, SensorParams, SimParams, SimUR5e
from robot.trajectory import JointTrajectory, MotionLimits

Q_HOME = np.array([0.0, -1.9, 1.9, -1.57, -1.57, 0.0])
ONE_KG = InertialParams(1.0, (0.0, 0.01, 0.08), (1e-3, 1e-3, 1e-3, 0.0, 0.0, 0.0))
QUIET = SimParams(  # the rigid-body physics alone: no error model, no sensor errors
    sensor=SensorParams(
        errors="ideal",
        bias_std_n=0.0,
        bias_std_nm=0.0,
        drift_n_per_sqrt_s=0.0,
        drift_nm_per_sqrt_s=0.0,
        noise_std_n=0.0,
        noise_std_nm=0.0,
    )
)


def _sim(params: SimParams = QUIET, seed: int = 0, grasp: bool = True) -> SimUR5e:
    sim = SimUR5e(params, ONE_KG, np.random.default_rng(seed), Q_HOME)
    if grasp:
        sim.set_gripper(True)
        for _ in range(200):
            sim.sync()
        assert sim.truth.object_attached
    return sim


def test_sim_is_a_backend() -> None:
    sim = _sim(grasp=False)
    assert isinstance(sim, Backend)
    assert sim.period_s == 0.002


def test_step_response_shows_the_servo_lag() -> None:
    sim = _sim(grasp=False)
    target = Q_HOME + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.2])
    sim.command_joints(target)
    moved = []
    for _ in range(250):
        sim.sync()
        moved.append((sim.read().q_rad[5] - Q_HOME[5]) / 0.2)
    moved_arr = np.array(moved)
    t_half_s = (np.argmax(moved_arr >= 0.5) + 1) * sim.period_s
    assert 0.015 <= t_half_s <= 0.05  # tens of ms, not one cycle
    assert moved_arr[2] < 0.05  # nothing happens in the first cycles
    assert moved_arr[-1] == pytest.approx(1.0, abs=1e-3)  # it gets there
    assert moved_arr.max() < 1.01  # without overshoot


def test_ramp_is_followed_with_about_34_ms_lag() -> None:
    sim = _sim(grasp=False)
    speed = 0.4  # rad/s on joint 1
    for k in range(1, 401):
        sim.command_joints(Q_HOME + np.array([speed * k * sim.period_s, 0, 0, 0, 0, 0]))
        sim.sync()
    lag_s = (speed * 400 * sim.period_s - (sim.read().q_rad[0] - Q_HOME[0])) / speed
    assert 0.030 <= lag_s <= 0.040
    assert sim.read().dq_rad_s[0] == pytest.approx(speed, rel=1e-3)


def test_commanded_speed_beyond_the_limit_is_capped() -> None:
    sim = _sim(grasp=False)
    sim.command_joints(Q_HOME + np.array([3.0, 0, 0, 0, 0, 0]))
    peak = 0.0
    for _ in range(600):
        sim.sync()
        peak = max(peak, abs(sim.read().dq_rad_s[0]))
    assert peak == pytest.approx(np.pi, rel=1e-6)


def test_target_beyond_the_joint_range_stops_at_the_limit() -> None:
    q0 = Q_HOME.copy()
    q0[5] = 6.0
    sim = SimUR5e(QUIET, ONE_KG, np.random.default_rng(0), q0)
    sim.command_joints(q0 + np.array([0, 0, 0, 0, 0, 2.0]))
    for _ in range(400):
        sim.sync()
    assert sim.read().q_rad[5] == pytest.approx(2 * np.pi)
    assert sim.read().dq_rad_s[5] == pytest.approx(0.0, abs=1e-9)


def _com_base(q: np.ndarray, body: InertialParams) -> np.ndarray:
    t = dh_forward_kinematics(q)
    return t[:3, :3] @ np.array(body.com_m) + t[:3, 3]


def test_acceleration_adds_the_inertial_force_with_its_sign_and_size() -> None:
    sim = _sim()
    load = ROBOTIQ_2F85.combined(ONE_KG)
    trajectory = JointTrajectory(Q_HOME, MotionLimits(1.0, 3.0, 30.0))
    trajectory.set_target(Q_HOME + np.array([1.0, 0.4, -0.5, 0.3, 0.6, 0.8]))
    qs, readings = [], []
    while not trajectory.done:
        sim.command_joints(trajectory.step().q_rad)
        sim.sync()
        qs.append(sim.read().q_rad)
        readings.append(sim.read().wrench_sensor[:3])
    for _ in range(40):
        sim.sync()
        qs.append(sim.read().q_rad)
        readings.append(sim.read().wrench_sensor[:3])
    dt = sim.period_s
    p = np.array([_com_base(q, load) for q in qs])
    accel_base = (p[2:] - 2 * p[1:-1] + p[:-2]) / dt**2  # central differences of the DH COM
    gravity = np.array([0.0, 0.0, -9.81])
    rotations = [dh_forward_kinematics(q)[:3, :3] for q in qs[1:-1]]
    expected = np.array(
        [r.T @ (load.mass_kg * (a - gravity)) for r, a in zip(rotations, accel_base, strict=True)]
    )
    static = np.array([r.T @ (-load.mass_kg * gravity) for r in rotations])
    measured = np.array(readings[1:-1])
    inertial = measured - static
    assert np.max(np.linalg.norm(expected - static, axis=1)) > 2.0  # a real inertial part
    assert np.max(np.abs(measured - expected)) < 0.02
    # Sign: the inertial part points along the COM's acceleration (rotated into the sensor).
    big = np.linalg.norm(inertial, axis=1) > 1.0
    along = [
        float(np.dot(r @ f, a))
        for r, f, a, b in zip(rotations, inertial, accel_base, big, strict=True)
        if b
    ]
    assert along and min(along) > 0.0


def test_actual_acceleration_differs_from_the_commanded_one() -> None:
    sim = _sim()
    trajectory = JointTrajectory(Q_HOME, MotionLimits(1.0, 3.0, 30.0))
    trajectory.set_target(Q_HOME + np.array([0.8, 0, 0, 0, 0, 0]))
    commanded, actual = [], []
    prev = sim.read().dq_rad_s[0]
    while not trajectory.done:
        sample = trajectory.step()
        sim.command_joints(sample.q_rad)
        sim.sync()
        commanded.append(sample.ddq_rad_s2[0])
        actual.append((sim.read().dq_rad_s[0] - prev) / sim.period_s)
        prev = sim.read().dq_rad_s[0]
    gap = np.max(np.abs(np.array(commanded) - np.array(actual)))
    assert gap > 0.5  # lag: at 30 rad/s^3 the actual acceleration trails by ~1 rad/s^2


def test_external_force_on_the_held_object_appears_in_the_reading() -> None:
    sim = _sim()
    sim.sync()
    before = sim.read().wrench_sensor
    force = np.array([[3.0, -2.0, 6.0]])
    point = np.array([[0.02, 0.0, 0.15]])
    sim.apply_contact(force, point)
    for _ in range(50):  # the arm gives a little under the push, then the servo holds it
        sim.sync()
    delta = sim.read().wrench_sensor - before
    # The sensor carries what the flange applies: an external push relieves it by as much.
    assert np.allclose(delta[:3], -force[0], atol=0.02)
    assert np.allclose(delta[3:], -np.cross(point[0], force[0]), atol=0.005)
    sim.clear_contact()
    for _ in range(50):
        sim.sync()
    assert np.allclose(sim.read().wrench_sensor, before, atol=0.01)


def test_several_contact_points_add_up_to_one_wrench_about_the_sensor() -> None:
    sim = _sim()
    forces = np.array([[3.0, -2.0, 6.0], [-1.0, 4.0, 0.5], [0.2, 0.1, -2.0]])
    points = np.array([[0.02, 0.0, 0.15], [-0.03, 0.01, 0.12], [0.0, 0.04, 0.18]])
    sim.apply_contact(forces, points)
    wrench = sim.truth.contact_wrench_sensor
    np.testing.assert_allclose(wrench[:3], forces.sum(axis=0), atol=1e-12)
    np.testing.assert_allclose(wrench[3:], np.cross(points, forces).sum(axis=0), atol=1e-12)
    with pytest.raises(ParameterError, match="forces_sensor_n"):
        sim.apply_contact(np.array([[np.inf, 0.0, 0.0]]), points[:1])


def test_force_on_a_free_object_does_not_reach_the_sensor_but_on_the_gripper_does() -> None:
    sim = _sim(grasp=False)
    sim.sync()
    before = sim.read().wrench_sensor
    sim.apply_contact(np.array([[0.0, 0.0, 5.0]]), np.array([[0.0, 0.0, 0.15]]))
    sim.sync()
    assert np.allclose(sim.read().wrench_sensor, before, atol=1e-9)
    sim.apply_contact(np.array([[0.0, 0.0, 5.0]]), np.array([[0.0, 0.0, 0.05]]), on="gripper")
    for _ in range(50):
        sim.sync()
    assert sim.read().wrench_sensor[2] == pytest.approx(before[2] - 5.0, abs=0.02)


def test_bad_inputs_raise_parameter_errors() -> None:
    sim = _sim(grasp=False)
    with pytest.raises(ParameterError):
        sim.command_joints(np.array([0.0, np.nan, 0, 0, 0, 0]))
    with pytest.raises(ParameterError):
        sim.command_joints(np.zeros(5))
    with pytest.raises(ParameterError):
        sim.apply_contact(np.zeros((2, 3)), np.zeros((1, 3)))
    with pytest.raises(ParameterError):
        sim.apply_contact(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ParameterError):
        sim.apply_contact(np.array([[0.0, np.inf, 0.0]]), np.zeros((1, 3)))
    with pytest.raises(ParameterError):
        sim.apply_contact(np.zeros((1, 3)), np.zeros((1, 3)), on="elbow")  # type: ignore[arg-type]
    with pytest.raises(ParameterError):
        SimUR5e(QUIET, ONE_KG, np.random.default_rng(0), np.full(6, 7.0))
    with pytest.raises(ParameterError):
        ArmParams(lag_s=0.0)
    with pytest.raises(ParameterError):
        ArmParams(substeps=0)


def test_closed_sim_refuses_to_run_and_keeps_the_gripper_shut() -> None:
    with _sim() as sim:
        pass
    assert sim.read().gripper.name == "CLOSED"
    assert sim.truth.object_attached
    with pytest.raises(BackendError):
        sim.sync()
    sim.close()  # twice is fine


def test_substeps_refine_but_do_not_change_the_motion() -> None:
    def final_state(substeps: int) -> np.ndarray:
        params = SimParams(arm=ArmParams(substeps=substeps), sensor=QUIET.sensor)
        sim = SimUR5e(params, ONE_KG, np.random.default_rng(0), Q_HOME)
        trajectory = JointTrajectory(Q_HOME, MotionLimits(1.0, 3.0, 30.0))
        trajectory.set_target(Q_HOME + np.array([0.5, -0.3, 0.4, 0.2, -0.6, 0.9]))
        for _ in range(300):
            sim.command_joints(trajectory.step().q_rad)
            sim.sync()
        return np.concatenate([sim.read().q_rad, sim.read().dq_rad_s])

    # The servo and lag are integrated exactly, so only rounding differs.
    assert np.allclose(final_state(1), final_state(4), atol=1e-9)


def test_skipping_rnea_aba_without_contact_changes_nothing() -> None:
    def run(skip: bool) -> np.ndarray:
        sim = _sim()
        sim._arm.skip_free_dynamics = skip
        trajectory = JointTrajectory(Q_HOME, MotionLimits(1.0, 3.0, 30.0))
        trajectory.set_target(Q_HOME + np.array([0.7, -0.4, 0.5, 0.3, -0.5, 1.0]))
        out = []
        for _ in range(400):
            sim.command_joints(trajectory.step().q_rad)
            sim.sync()
            s = sim.read()
            out.append(np.concatenate([s.q_rad, s.dq_rad_s, s.wrench_sensor]))
        return np.array(out)

    # Computed torque on the true model: aba(rnea(ddq_des)) == ddq_des up to rounding.
    assert np.allclose(run(True), run(False), atol=1e-9, rtol=0)


def test_a_contact_deflects_the_servo_by_forward_dynamics() -> None:
    # The sim finds the contact's effect with one aba on a gravity-free copy at rest
    # (M^-1 J^T f); it must equal the full computed-torque pair aba(rnea(ddq_des), f) - ddq_des.
    import pinocchio as pin

    sim = _sim()
    arm = sim._arm
    wrench_joint6 = np.array([3.0, -2.0, 5.0, 0.1, 0.2, -0.05])
    arm.set_external_wrench_joint6(wrench_joint6)
    q = np.asarray(arm.q_rad)
    dq = np.array([0.2, -0.1, 0.3, 0.1, -0.2, 0.4])
    ddq_des = np.array([0.5, -0.3, 0.2, 0.1, 0.0, -0.4])
    model = arm._model
    data = model.createData()
    fext = pin.StdVec_Force()
    for _ in range(model.njoints - 1):
        fext.append(pin.Force.Zero())
    fext.append(pin.Force(wrench_joint6))
    full = pin.aba(model, data, q, dq, pin.rnea(model, data, q, dq, ddq_des), fext) - ddq_des
    zeros = np.zeros(6)
    one_call = pin.aba(arm._model_free, arm._data_free, q, zeros, zeros, fext)
    assert np.allclose(one_call, full, atol=1e-9, rtol=0)
    assert np.linalg.norm(one_call) > 1e-3  # the contact does deflect the arm


def test_holding_still_the_shortcut_step_gives_the_computed_bits() -> None:
    # Holding still, the servo reaches an exact fixed point and the arm then skips the step
    # (same z, same bits) and the sensor skips rnea: both must equal computing them afresh.
    import pinocchio as pin

    sim = _sim(SimParams())
    for _ in range(3000):
        sim.command_joints(Q_HOME)
        sim.sync()
    arm = sim._arm
    sim.command_joints(Q_HOME)
    z = arm._z.copy()
    assert z.tobytes() == arm._last_z_bytes  # the shortcut is taken on this step
    y = arm._step_matrices[0].dot(z)
    q_before = arm.q_rad
    sim.sync()
    assert arm.q_rad is q_before
    assert np.array_equal(arm.q_rad, y[2]) and np.array_equal(arm.dq_rad_s, y[3])
    assert np.array_equal(arm.ddq_rad_s2, y[4])
    model, data, force_joint6 = sim._sensor_now
    fresh = model.createData()
    pin.rnea(model, fresh, arm.q_rad, arm.dq_rad_s, arm.ddq_rad_s2)
    assert np.array_equal(sim.truth.wrench_true_sensor, fresh.f[6].vector)
