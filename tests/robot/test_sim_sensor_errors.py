"""The simulated arm's error model: each part alone on a known input, and the whole on the arm.

Parts are checked one at a time: a sim whose ranges switch every other part off (zero
ranges, a cut-off far above the sample rate) and whose sensor has no bias, drift or noise
reads the rigid-body wrench plus that part alone.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from robot.errors import ParameterError
from robot.model import ROBOTIQ_2F85, InertialParams
from robot.sim import SensorParams, SimParams, SimUR5e
from robot.sim.errors import (
    ArmRinging,
    CableWrench,
    ErrorRanges,
    HoseSwing,
    MountingRotation,
    SensorDynamics,
    SensorErrorModel,
    StructuralVibration,
)
from robot.sim.sensor import WristSensor
from robot.trajectory import JointTrajectory, MotionLimits

Q_HOME = np.array([0.0, -1.9, 1.9, -1.57, -1.57, 0.0])
OBJECT = InertialParams(1.0, (0.0, 0.01, 0.08), (1e-3, 1e-3, 1e-3, 0.0, 0.0, 0.0))
PERIOD_S = 0.002
#: Every part off: the rigid-body wrench of the nominal bodies, through a perfect sensor.
OFF = ErrorRanges(
    tool_mass_error=0.0,
    tool_com_error_m=0.0,
    tool_inertia_error=0.0,
    object_size_m=(0.08, 0.08),  # the 8 cm cube the compensation assumes
    mounting_deg=(0.0, 0.0),
    lowpass_hz=(1000.0, 1000.0),
    latency_s=(0.0, 0.0),
    cable_peak_n=(0.0, 0.0),
    cable_peak_nm=(0.0, 0.0),
    vibration_n_per_m_s2=(0.0, 0.0),
    ringing_gain=(0.0, 0.0),
    swing_kg=(0.0, 0.0),
)
QUIET = SensorParams(
    bias_std_n=0.0,
    bias_std_nm=0.0,
    drift_n_per_sqrt_s=0.0,
    drift_nm_per_sqrt_s=0.0,
    noise_std_n=0.0,
    noise_std_nm=0.0,
)


def _sim(seed: int = 0, sensor: SensorParams = QUIET, **ranges: object) -> SimUR5e:
    """A sim holding OBJECT at home, with only the given ranges switched on."""
    params = SimParams(sensor=sensor, error_ranges=dataclasses.replace(OFF, **ranges))
    sim = SimUR5e(params, OBJECT, np.random.default_rng(seed), Q_HOME)
    sim.set_gripper(True)
    for _ in range(200):
        sim.sync()
    assert sim.truth.object_attached
    return sim


def _move(sim: SimUR5e, offset: np.ndarray, limits: MotionLimits) -> tuple[np.ndarray, ...]:
    """Drive a Ruckig motion by ``offset`` [rad] and back; (readings, true rigid-body wrench,
    joints) of every sample (n, 6)."""
    start = sim.read().q_rad.copy()
    trajectory = JointTrajectory(start, limits)
    readings, truth, joints = [], [], []
    for goal in (start + offset, start):
        trajectory.set_target(goal)
        while not trajectory.done:
            sim.command_joints(trajectory.step().q_rad)
            sim.sync()
            readings.append(sim.read().wrench_sensor.copy())
            truth.append(sim.truth.wrench_true_sensor.copy())
            joints.append(sim.read().q_rad.copy())
    return np.array(readings), np.array(truth), np.array(joints)


FAST = MotionLimits(1.0, 3.0, 30.0)
OFFSET = np.array([0.8, 0.4, -0.5, 0.7, 0.6, 1.0])


# --- each part alone -----------------------------------------------------------------------


def test_with_every_part_off_the_reading_is_the_rigid_body_wrench() -> None:
    readings, truth, _ = _move(_sim(), OFFSET, FAST)
    assert np.max(np.abs(readings - truth)) < 1e-6


def test_the_latency_shows_as_a_lag_of_the_inertial_wrench() -> None:
    readings, truth, _ = _move(_sim(latency_s=(0.006, 0.006)), OFFSET, FAST)
    # The motion's inertial (and changing gravity) wrench arrives three samples late.
    lags = range(6)
    errors = [np.max(np.abs(readings[lag:] - truth[: len(truth) - lag])) for lag in lags]
    assert int(np.argmin(errors)) == 3
    assert errors[3] < 1e-4 < errors[0]
    assert np.max(np.abs(truth[1:] - truth[:-1])) > 0.01  # the wrench did change


def test_a_fractional_latency_reads_between_two_samples() -> None:
    dynamics = SensorDynamics(cutoff_hz=1e6, latency_s=0.005, period_s=PERIOD_S)
    ramp = [np.full(6, float(k)) for k in range(12)]
    out = [dynamics.step(x)[0] for x in ramp]
    assert out[-1] == pytest.approx(ramp[-1][0] - 2.5)  # 5 ms = 2.5 samples behind


def test_the_low_pass_has_its_cut_off() -> None:
    cutoff = 80.0
    dynamics = SensorDynamics(cutoff_hz=cutoff, latency_s=0.0, period_s=PERIOD_S)
    t = np.arange(5000) * PERIOD_S
    out = np.array([dynamics.step(np.full(6, math.sin(2 * math.pi * cutoff * tk)))[0] for tk in t])
    gain = np.sqrt(2.0 * np.mean(out[1000:] ** 2))
    assert gain == pytest.approx(1.0 / math.sqrt(2.0), rel=0.15)  # -3 dB at the cut-off


def test_the_error_model_runs_mounting_filter_and_latency_as_the_parts_do() -> None:
    model = SensorErrorModel.draw(ErrorRanges(), np.random.default_rng(4), PERIOD_S)
    parts = SensorDynamics(model.dynamics.cutoff_hz, model.dynamics.latency_s, PERIOD_S)
    turn = model.mounting.wrench_matrix()
    rng = np.random.default_rng(5)
    q = Q_HOME.copy()
    q.setflags(write=False)
    for k in range(200):
        wrench = rng.standard_normal(6)
        fused = model.sense(wrench, q, (0.0, 0.0, 0.0), [[1, 0, 0], [0, 1, 0]], [0.0] * 3, k)
        alone = parts.step(turn @ (wrench + model.cable.at(q)))
        assert np.allclose(fused, alone, atol=1e-12)


def test_the_cable_wrench_is_smooth_repeats_at_the_same_pose_and_has_its_peak() -> None:
    ranges = ErrorRanges()
    cable = CableWrench.draw(ranges, np.random.default_rng(1))
    rng = np.random.default_rng(2)
    q = rng.uniform(-math.pi, math.pi, 6)
    again = q.copy()  # another array, the same pose
    assert np.array_equal(cable.at(q), cable.at(again))
    step = 1e-3
    change = np.abs(cable.at(q + step) - cable.at(q))
    assert np.all(change < 6 * 2 * step * cable.peak())  # |dw/dq| bounded by the series
    peaks = cable.peak()
    assert np.all((ranges.cable_peak_n[0] <= peaks[:3]) & (peaks[:3] <= ranges.cable_peak_n[1]))
    assert np.all((ranges.cable_peak_nm[0] <= peaks[3:]) & (peaks[3:] <= ranges.cable_peak_nm[1]))
    samples = np.array([cable.at(p) for p in rng.uniform(-math.pi, math.pi, (2000, 6))])
    assert np.all(np.max(np.abs(samples), axis=0) <= peaks * (1 + 1e-9))


def test_on_the_arm_the_cable_wrench_comes_back_with_the_pose() -> None:
    sim = _sim(cable_peak_n=(0.5, 0.5), cable_peak_nm=(0.05, 0.05))
    before = sim.read().wrench_sensor - sim.truth.wrench_true_sensor
    readings, truth, _ = _move(sim, OFFSET, FAST)
    for _ in range(300):  # the servo settles back exactly onto the start
        sim.sync()
    after = sim.read().wrench_sensor - sim.truth.wrench_true_sensor
    away = readings - truth
    assert np.max(np.abs(away[:, :3] - before[:3])) > 0.05  # it changed along the way
    assert np.allclose(after, before, atol=1e-6)


def test_vibration_grows_with_the_flange_acceleration() -> None:
    vibration = StructuralVibration.draw(ErrorRanges(), np.random.default_rng(3))
    t = np.arange(2000) * PERIOD_S

    def rms(accel: float) -> float:
        f = np.array([vibration.force(accel, tk) for tk in t])
        return float(np.sqrt(np.mean(np.sum(f**2, axis=1))))

    assert rms(0.0) == 0.0
    assert rms(2.0) == pytest.approx(2.0 * rms(1.0))
    low, high = ErrorRanges().vibration_n_per_m_s2
    assert low / 2 <= rms(1.0) <= high * math.sqrt(2)  # two lines within their gains


def test_on_the_arm_a_faster_motion_vibrates_more() -> None:
    def line_rms(limits: MotionLimits) -> float:
        readings, truth, _ = _move(_sim(vibration_n_per_m_s2=(0.1, 0.1)), OFFSET, limits)
        return float(np.sqrt(np.mean((readings - truth)[:, :3] ** 2)))

    assert line_rms(MotionLimits(1.0, 4.0, 40.0)) > 1.5 * line_rms(MotionLimits(0.5, 1.0, 5.0))


def test_the_mounting_rotation_turns_a_known_force_by_the_drawn_angle() -> None:
    mounting = MountingRotation.draw(ErrorRanges(), np.random.default_rng(6))
    low, high = ErrorRanges().mounting_deg
    assert math.radians(low) <= mounting.angle_rad <= math.radians(high)
    axis = np.array(mounting.axis)
    force = np.cross(axis, [0.3, -0.5, 0.8])  # perpendicular to the axis
    force *= 10.0 / np.linalg.norm(force)
    turned = (mounting.wrench_matrix() @ np.r_[force, 0.0, 0.0, 0.0])[:3]
    angle = math.acos(float(force @ turned) / (np.linalg.norm(force) * np.linalg.norm(turned)))
    assert angle == pytest.approx(mounting.angle_rad, rel=1e-9)
    assert np.linalg.norm(turned) == pytest.approx(10.0)


def test_on_the_arm_the_mounting_turns_the_weight_by_at_most_the_angle() -> None:
    sim = _sim(seed=7, mounting_deg=(1.5, 1.5))
    sim.sync()
    reading, true = sim.read().wrench_sensor[:3], sim.truth.wrench_true_sensor[:3]
    angle = math.acos(float(reading @ true) / (np.linalg.norm(reading) * np.linalg.norm(true)))
    assert 0.0 < angle <= math.radians(1.5) + 1e-9
    assert np.linalg.norm(reading) == pytest.approx(np.linalg.norm(true))


def test_the_true_tool_differs_from_the_nominal_within_its_ranges() -> None:
    ranges = ErrorRanges()
    masses, coms, inertias = [], [], []
    for seed in range(20):
        tool = SimUR5e(SimParams(), OBJECT, np.random.default_rng(seed), Q_HOME).truth.tool
        masses.append(tool.mass_kg / ROBOTIQ_2F85.mass_kg - 1.0)
        coms.append(np.subtract(tool.com_m, ROBOTIQ_2F85.com_m))
        inertias.append(tool.inertia_kgm2[0] / ROBOTIQ_2F85.inertia_kgm2[0] - 1.0)
    assert np.max(np.abs(masses)) <= ranges.tool_mass_error and np.min(np.abs(masses)) > 0.0
    assert np.max(np.abs(coms)) <= ranges.tool_com_error_m
    assert np.max(np.abs(inertias)) <= ranges.tool_inertia_error
    assert np.std(masses) > ranges.tool_mass_error / 4  # spread over the range


def test_the_true_object_keeps_its_mass_and_com_but_not_the_cube_inertia() -> None:
    truth = SimUR5e(SimParams(), OBJECT, np.random.default_rng(8), Q_HOME).truth.payload
    assert truth.mass_kg == OBJECT.mass_kg and truth.com_m == OBJECT.com_m
    cube = OBJECT.mass_kg * 0.08**2 / 6.0
    assert not np.allclose(truth.inertia_kgm2[:3], cube)
    low, high = ErrorRanges().object_size_m
    assert all(
        OBJECT.mass_kg * low**2 / 6 <= i <= OBJECT.mass_kg * high**2 / 6
        for i in truth.inertia_kgm2[:3]
    )


def test_a_sudden_contact_change_rings_and_a_slow_one_hardly_does() -> None:
    ring = ArmRinging(frequency_hz=20.0, damping_ratio=0.1, gain=0.1, period_s=PERIOD_S)
    step = [ring.step([10.0, 0.0, 0.0]) for _ in range(500)]
    x = np.array([s[0] if s is not None else 0.0 for s in step])
    assert 0.6 <= np.max(np.abs(x)) <= 1.0  # about gain x the 10 N change
    crossings = np.flatnonzero(np.diff(np.sign(x[:200])) != 0)
    period = 2 * np.mean(np.diff(crossings)) * PERIOD_S
    assert period == pytest.approx(1.0 / 20.0, rel=0.05)
    assert np.max(np.abs(x[-50:])) < 0.05 * np.max(np.abs(x))  # it dies out
    slow = ArmRinging(frequency_hz=20.0, damping_ratio=0.1, gain=0.1, period_s=PERIOD_S)
    ramp = [slow.step([10.0 * min(k / 250, 1.0), 0.0, 0.0]) for k in range(500)]
    y = np.array([s[0] if s is not None else 0.0 for s in ramp])
    assert np.max(np.abs(y)) < 0.1 * np.max(np.abs(x))


def test_on_the_arm_a_tap_rings_in_the_reading() -> None:
    sim = _sim(ringing_gain=(0.1, 0.1), ringing_hz=(25.0, 25.0), ringing_damping=(0.1, 0.1))
    sim.apply_contact(np.array([[0.0, 0.0, 8.0]]), np.array([[0.0, 0.0, 0.15]]))
    for _ in range(10):
        sim.sync()
    sim.clear_contact()
    after = []
    for _ in range(100):
        sim.sync()
        after.append(sim.read().wrench_sensor[2] - sim.truth.wrench_true_sensor[2])
    # Two sudden changes of 8 N (on, off) at gain 0.1: each rings up to 0.8 N; 20 ms apart
    # (half the mode's period) they add up.
    assert 0.3 < np.max(np.abs(after)) < 2 * 0.1 * 8.0
    assert np.max(np.abs(after[-20:])) < 0.3 * np.max(np.abs(after))  # and it decays


def test_the_hanging_cable_trails_an_acceleration_with_its_mass() -> None:
    swing = HoseSwing(frequency_hz=1.0, damping_ratio=0.3, mass_kg=0.2, period_s=PERIOD_S)
    tug = [swing.step(0.5, 0.0) for _ in range(5000)][-1]
    assert tug is not None and tug[0] == pytest.approx(-0.2 * 0.5, rel=1e-3)
    assert swing.step(0.0, 0.0) is not None  # it swings on after the arm stops
    still = HoseSwing(frequency_hz=1.0, damping_ratio=0.3, mass_kg=0.2, period_s=PERIOD_S)
    assert still.step(0.0, 0.0) is None


# --- the whole model -----------------------------------------------------------------------


def test_ideal_reads_the_rigid_body_wrench_plus_the_sensors_own_errors_bit_for_bit() -> None:
    """ "ideal" is the model without the error model: the sensor's bias, drift and noise,
    drawn from the same generator as ever (the error model's is spawned after it)."""
    params = SimParams(sensor=SensorParams(errors="ideal"))
    sim = SimUR5e(params, OBJECT, np.random.default_rng(9), Q_HOME)
    sensor_rng, _ = np.random.default_rng(9).spawn(2)
    reference = WristSensor(params.sensor, sensor_rng, PERIOD_S)
    reference.sample(np.zeros(6), 0.0)  # the reading taken at construction
    assert sim.truth.tool == ROBOTIQ_2F85 and sim.truth.payload == OBJECT
    sim.set_gripper(True)
    trajectory = JointTrajectory(Q_HOME, FAST)
    trajectory.set_target(Q_HOME + OFFSET)
    for k in range(600):
        sim.command_joints(trajectory.step().q_rad)
        if k == 300:
            sim.apply_contact(np.array([[1.0, -2.0, 4.0]]), np.array([[0.0, 0.0, 0.12]]))
        sim.sync()
        state = sim.read()
        expected = reference.sample(sim.truth.wrench_true_sensor.copy(), state.t_s)
        assert state.wrench_sensor.tobytes() == expected.tobytes()


def test_the_error_model_leaves_the_sensors_own_draws_alone() -> None:
    ideal = SimUR5e(
        SimParams(sensor=SensorParams(errors="ideal")), OBJECT, np.random.default_rng(10), Q_HOME
    )
    real = SimUR5e(SimParams(), OBJECT, np.random.default_rng(10), Q_HOME)
    assert np.array_equal(ideal.truth.bias_sensor, real.truth.bias_sensor)
    assert real.truth.errors is not None and ideal.truth.errors is None


def test_same_seed_same_readings_other_seed_other_errors() -> None:
    def readings(seed: int) -> np.ndarray:
        sim = _sim(seed, sensor=SensorParams(), **dataclasses.asdict(ErrorRanges()))
        sim.apply_contact(np.array([[0.0, 3.0, 0.0]]), np.array([[0.0, 0.0, 0.15]]))
        return _move(sim, OFFSET, FAST)[0]

    a, b, c = readings(11), readings(11), readings(12)
    assert a.tobytes() == b.tobytes()
    assert not np.allclose(a, c)


def test_holding_still_the_settled_shortcut_changes_nothing() -> None:
    def run(shortcut: bool) -> bytes:
        sim = _sim(13, sensor=SensorParams(), **dataclasses.asdict(ErrorRanges()))
        sim.skip_settled_errors = shortcut
        out = [_move(sim, OFFSET, FAST)[0]]
        for k in range(400):  # still, then a contact, then still again
            if k == 200:
                sim.apply_contact(np.array([[0.0, 3.0, 0.0]]), np.array([[0.0, 0.0, 0.15]]))
            sim.sync()
            out.append(sim.read().wrench_sensor[None, :])
        return np.concatenate(out).tobytes()

    assert run(True) == run(False)


def test_realistic_defaults_leave_a_moving_arm_a_slow_residual() -> None:
    """Against the rigid-body wrench, the default error model adds tenths of a newton along
    a motion and nothing like it at rest (besides the noise)."""
    sim = _sim(14, sensor=QUIET, **dataclasses.asdict(ErrorRanges()))
    readings, truth, _ = _move(sim, OFFSET, MotionLimits(0.5, 1.0, 5.0))
    error = (readings - truth)[:, :3]
    change = error - error[0]
    assert 0.05 < float(np.sqrt(np.mean(change**2))) < 2.0


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("mounting_deg", (2.0, 1.0)),
        ("latency_s", (0.0, 1.0)),
        ("cable_peak_n", (0.1,)),
        ("tool_mass_error", -0.1),
        ("lowpass_hz", (math.nan, 100.0)),
    ],
)
def test_bad_ranges_name_the_field(field: str, value: object) -> None:
    with pytest.raises(ParameterError) as info:
        ErrorRanges(**{field: value})  # type: ignore[arg-type]
    assert info.value.field == field


def test_the_errors_mode_is_checked() -> None:
    with pytest.raises(ParameterError) as info:
        SensorParams(errors="wild")  # type: ignore[arg-type]
    assert info.value.field == "errors"
