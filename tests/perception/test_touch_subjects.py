"""Simulated subjects differ and stay within their habits; the transmission and background
stages behave like the arm and sensor they stand for."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from perception.errors import ParameterError
from perception.gestures import Gesture
from perception.touch import (
    END_EFFECTOR,
    FLANGE_PLATE,
    BackgroundParams,
    Subject,
    TapParams,
    TransmissionParams,
    draw_transmission,
    make_subjects,
    no_contact,
    tap,
    transmit,
)

FS_HZ = 500.0


def test_make_subjects_gives_distinct_reproducible_people() -> None:
    a = make_subjects(24, np.random.default_rng(0))
    b = make_subjects(24, np.random.default_rng(0))
    assert a == b
    assert [s.subject_id for s in a] == list(range(24))
    assert len({dataclasses.astuple(s)[1:] for s in a}) == 24
    assert len({round(s.strength, 6) for s in a}) == 24
    assert all(8.0 <= s.tremor_hz <= 12.0 for s in a)


def test_subject_habits_show_in_their_draws() -> None:
    rng = np.random.default_rng(1)
    doubles = Subject(0, double_tap_rate=1.0)
    singles = Subject(1, double_tap_rate=0.0)
    assert all(doubles.draw_tap(rng).is_double for _ in range(20))
    assert not any(singles.draw_tap(rng).is_double for _ in range(20))
    rubber = Subject(2, rub_rate=1.0)
    assert all(rubber.draw_slip(rng).mode == "rub" for _ in range(20))
    strong, weak = Subject(3, strength=1.6), Subject(4, strength=0.6)
    f_strong = np.median([strong.draw_touch(rng).force_n for _ in range(200)])
    f_weak = np.median([weak.draw_touch(rng).force_n for _ in range(200)])
    assert f_strong > 2.0 * f_weak


def test_contacts_land_on_the_surface_touched() -> None:
    rng = np.random.default_rng(2)
    subject = Subject(0)
    for surface in (END_EFFECTOR, FLANGE_PLATE):
        for _ in range(50):
            p = np.asarray(subject.draw_touch(rng, surface).point_m)
            assert surface.z_min_m - 1e-9 <= p[2] <= surface.z_max_m + 1e-9
            assert np.hypot(p[0], p[1]) <= surface.radius_m + 1e-9


def test_subject_rejects_out_of_range_traits_and_no_contact_draw() -> None:
    with pytest.raises(ParameterError, match="strength"):
        Subject(0, strength=10.0)
    with pytest.raises(ParameterError, match="gesture"):
        Subject(0).draw(Gesture.NO_CONTACT, np.random.default_rng(0))


def _ring_time_s(params: TransmissionParams) -> float:
    trace = tap(TapParams(10.0, 0.03, (0.0, 0.0, -1.0), (0.0, 0.0, 0.1)), np.random.default_rng(0))
    contact = np.zeros((500, 6))
    contact[: trace.t_s.size] = trace.wrench_sensor()
    seen = transmit(contact, params, FS_HZ)
    loud = np.flatnonzero(np.abs(seen[:, 2]) > 0.5)  # 5 % of the peak
    return float(loud[-1] / FS_HZ - trace.offset_s)


def test_a_tap_rings_longer_through_an_end_effector_than_on_the_flange() -> None:
    rng = np.random.default_rng(3)
    for _ in range(5):
        with_ee = _ring_time_s(draw_transmission(rng, with_end_effector=True))
        bare = _ring_time_s(draw_transmission(rng, with_end_effector=False))
        assert with_ee > 0.05
        assert with_ee > 2.0 * bare


def test_transmission_passes_a_steady_force_unchanged() -> None:
    steady = np.tile([1.0, -2.0, 5.0, 0.1, 0.0, -0.2], (1000, 1))
    out = transmit(steady, TransmissionParams(20.0, 0.1), FS_HZ)
    np.testing.assert_allclose(out, steady, atol=1e-9)


def test_no_contact_is_small_noise_around_a_slowly_drifting_offset() -> None:
    params = BackgroundParams(noise_force_n=0.1, offset_force_n=0.3, drift_force_n=0.2)
    reading = no_contact(30_000, params, np.random.default_rng(4), FS_HZ)
    step = np.diff(reading[:, :3], axis=0)
    # Sample-to-sample change is the white noise (std * sqrt 2), not the drift.
    assert 0.1 < float(np.std(step)) < 0.2
    assert float(np.abs(reading[:, :3]).max()) < 3.0
    assert float(np.abs(reading[:, 3:]).max()) < 0.3


def test_a_slow_person_with_long_ramps_still_draws_valid_sustained_gestures() -> None:
    # Long ramps and quick durations must still draw a touch or grab longer than its own rise
    # and release (subject 70 of make_splits(n_subjects=96) is such a person).
    slow = Subject(subject_id=0, speed=0.3, ramp_s=0.6)
    rng = np.random.default_rng(0)
    for _ in range(200):
        for params in (slow.draw_touch(rng), slow.draw_grab(rng), slow.draw_slip(rng)):
            assert params.duration_s > params.style.rise_s + params.style.release_s
