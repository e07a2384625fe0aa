"""The simulated wrist sensor: static load, noise, bias, saturation, faults, determinism."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from robot.errors import ParameterError
from robot.model import ROBOTIQ_2F85, InertialParams, dh_forward_kinematics
from robot.sim import FAULT_KINDS, SensorParams, SimParams, SimUR5e

Q_HOME = np.array([0.0, -1.9, 1.9, -1.57, -1.57, 0.0])
Q_TILTED = np.array([0.4, -1.5, 1.2, -0.4, -1.0, 0.7])
ONE_KG = InertialParams(1.0, (0.01, -0.02, 0.07), (1e-3, 1e-3, 1e-3, 0.0, 0.0, 0.0))
#: Bias, drift and noise only, on the nominal bodies (the tests here check those).
IDEAL = SimParams(sensor=SensorParams(errors="ideal"))
QUIET = SensorParams(
    errors="ideal",
    bias_std_n=0.0,
    bias_std_nm=0.0,
    drift_n_per_sqrt_s=0.0,
    drift_nm_per_sqrt_s=0.0,
    noise_std_n=0.0,
    noise_std_nm=0.0,
)


def _holding(seed: int, q0: np.ndarray = Q_HOME, params: SimParams | None = None) -> SimUR5e:
    sim = SimUR5e(params or IDEAL, ONE_KG, np.random.default_rng(seed), q0)
    sim.set_gripper(True)
    for _ in range(200):  # > the longest gripper delay (0.3 s)
        sim.sync()
    assert sim.truth.object_attached
    return sim


def _readings(sim: SimUR5e, n: int) -> np.ndarray:
    out = []
    for _ in range(n):
        sim.sync()
        out.append(sim.read().wrench_sensor)
    return np.array(out)


def _static_wrench(q: np.ndarray, body: InertialParams) -> np.ndarray:
    """Wrench [N, Nm] the flange must apply to hold ``body`` still, in the sensor frame."""
    rotation = dh_forward_kinematics(q)[:3, :3]
    force = -body.mass_kg * rotation.T @ np.array([0.0, 0.0, -9.81])
    return np.concatenate([force, np.cross(body.com_m, force)])


@pytest.mark.parametrize("q0", [Q_HOME, Q_TILTED])
def test_mean_reading_at_rest_is_load_weight_plus_bias(q0: np.ndarray) -> None:
    sim = _holding(3, q0)
    readings = _readings(sim, 1000)
    expected = _static_wrench(q0, ROBOTIQ_2F85.combined(ONE_KG)) + sim.truth.bias_sensor
    # The mean of 1000 samples: 0.15 N noise -> 0.005 N standard error; drift ~ 0.01 N.
    assert np.all(np.abs(readings.mean(axis=0)[:3] - expected[:3]) < 0.05)
    assert np.all(np.abs(readings.mean(axis=0)[3:] - expected[3:]) < 0.005)
    assert np.linalg.norm(expected[:3] - sim.truth.bias_sensor[:3]) == pytest.approx(1.9 * 9.81)


def test_noise_and_bias_have_the_configured_size() -> None:
    sim = _holding(4)
    readings = _readings(sim, 1500)
    std = readings.std(axis=0)
    assert np.allclose(std[:3], 0.15, rtol=0.15)
    assert np.allclose(std[3:], 0.005, rtol=0.15)
    biases = np.array([_holding(s).truth.bias_sensor[:3] for s in range(12)])
    assert 0.8 < biases.std() < 3.5  # a few N, drawn per episode (std 2 N)


def test_noise_std_can_be_overridden() -> None:
    params = SimParams(sensor=dataclasses.replace(IDEAL.sensor, noise_std_n=0.6))
    readings = _readings(_holding(5, params=params), 1500)
    assert np.allclose(readings.std(axis=0)[:3], 0.6, rtol=0.15)


def test_quiet_sensor_reads_the_true_wrench_exactly() -> None:
    sim = _holding(6, Q_TILTED, SimParams(sensor=QUIET))
    reading = _readings(sim, 1)[0]
    assert np.allclose(reading, _static_wrench(Q_TILTED, ROBOTIQ_2F85.combined(ONE_KG)), atol=1e-6)


def test_readings_saturate_at_the_sensor_range() -> None:
    sim = _holding(7, params=SimParams(sensor=QUIET))
    sim.apply_contact(np.array([[0.0, 0.0, 200.0]]), np.array([[0.0, 0.0, 0.1]]))
    reading = _readings(sim, 5)[-1]
    assert reading[2] == -50.0
    sim.apply_contact(np.array([[80.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 0.3]]))
    reading = _readings(sim, 5)[-1]
    assert reading[0] == -50.0 and reading[4] == -10.0


def test_same_seed_same_samples_other_seed_other_samples() -> None:
    a, b, c = (
        _readings(_holding(11), 300),
        _readings(_holding(11), 300),
        _readings(_holding(12), 300),
    )
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_drift_is_a_slow_random_walk() -> None:
    params = SimParams(sensor=dataclasses.replace(IDEAL.sensor, drift_n_per_sqrt_s=0.5))
    sim = _holding(13, params=params)
    start = sim.truth.bias_sensor.copy()
    _readings(sim, 2500)  # 5 s
    moved = np.abs(sim.truth.bias_sensor[:3] - start[:3])
    assert np.all(moved < 0.5 * math.sqrt(5.0) * 4.5)  # within 4.5 sigma of the random walk
    assert np.any(moved > 0.05)


def _faulted(kind: str, magnitude: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    sim = _holding(21)
    before = _readings(sim, 50)
    sim.inject_sensor_fault(kind, 0.1, magnitude)
    during = _readings(sim, 50)
    after = _readings(sim, 50)
    return before, during, after


def test_nan_fault_reads_nan_for_its_duration() -> None:
    before, during, after = _faulted("nan")
    assert np.all(np.isnan(during)) and np.all(np.isfinite(before)) and np.all(np.isfinite(after))


def test_stale_fault_repeats_the_last_good_reading() -> None:
    before, during, after = _faulted("stale")
    assert np.all(during == before[-1])
    assert len(np.unique(after[:, 0])) == len(after)


def test_dropout_fault_reads_zeros() -> None:
    _, during, after = _faulted("dropout")
    assert np.all(during == 0.0) and np.all(after[:, 2] != 0.0)


def test_saturate_fault_pins_every_axis_at_its_range() -> None:
    _, during, _ = _faulted("saturate")
    assert np.all(np.abs(during[:, :3]) == 50.0) and np.all(np.abs(during[:, 3:]) == 10.0)


def test_spike_and_bias_jump_add_their_magnitude() -> None:
    before, during, after = _faulted("spike", 20.0)
    shift = during.mean(axis=0) - before.mean(axis=0)
    assert np.allclose(shift[:3], 20.0, atol=0.2)
    assert np.allclose(after.mean(axis=0)[:3], before.mean(axis=0)[:3], atol=0.2)
    sim = _holding(22)
    base = sim.truth.bias_sensor.copy()
    sim.inject_sensor_fault("bias_jump", math.inf, 3.0)
    _readings(sim, 1)
    assert np.allclose(sim.truth.bias_sensor[:3] - base[:3], 3.0, atol=0.01)


def test_a_zero_length_spike_is_seen_once() -> None:
    sim = _holding(23, params=SimParams(sensor=QUIET))
    base = _readings(sim, 1)[0]
    sim.inject_sensor_fault("spike", 0.0, 5.0)
    spiked = _readings(sim, 3)
    assert np.allclose(spiked[0, :3] - base[:3], 5.0) and np.allclose(spiked[1], base, atol=1e-9)


@pytest.mark.parametrize(
    ("kind", "duration_s", "magnitude"),
    [("melt", 0.1, 0.0), ("nan", -1.0, 0.0), ("spike", 0.1, math.nan)],
)
def test_bad_fault_requests_raise(kind: str, duration_s: float, magnitude: float) -> None:
    sim = _holding(24)
    with pytest.raises(ParameterError):
        sim.inject_sensor_fault(kind, duration_s, magnitude)


def test_fault_kinds_are_the_documented_six() -> None:
    assert set(FAULT_KINDS) == {"nan", "stale", "saturate", "spike", "bias_jump", "dropout"}


@pytest.mark.parametrize(
    ("field", "value"),
    [("noise_std_n", -0.1), ("force_limit_n", 0.0), ("bias_std_n", math.inf)],
)
def test_invalid_sensor_params_name_the_field(field: str, value: float) -> None:
    with pytest.raises(ParameterError) as info:
        SensorParams(**{field: value})
    assert info.value.field == field
