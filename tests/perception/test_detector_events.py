"""The detector's event logic: one onset and one offset per gesture, and revision pairs.

The classifier here is a small rule on the window (how long the force has been up at the
window's end, and how fast it rose), so that each test knows what the network would say;
the shipped network itself is exercised in test_detector_model.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from perception.detector import DetectorConfig, DetectorInputError, GestureDetector
from perception.errors import ParameterError
from perception.gestures import LABELS, Gesture, GestureEvent

FS_HZ = 500.0
OFFSET_N = np.array([0.3, -0.2, 0.1])  # the residual offset of the compensated signal


class RuleClassifier:
    """Says no contact unless the force at the window's end is above 0.25 N; then touch if the
    force has been above 0.15 N for 120 ms or rose slowly (under 0.1 N per sample), else tap."""

    window_samples = 300
    sample_rate_hz = FS_HZ

    def predict_proba(self, windows_sensor_n: np.ndarray) -> np.ndarray:
        out = np.zeros((windows_sensor_n.shape[0], len(LABELS)))
        for i, w in enumerate(windows_sensor_n):
            # The detector passes force minus its baseline; a 10 ms mean rejects the noise.
            c = np.cumsum(w, axis=0)
            m = np.linalg.norm((c[5:] - c[:-5]) / 5.0, axis=1)
            label = Gesture.NO_CONTACT
            if m[-1] > 0.25:
                low = np.flatnonzero(m < 0.15)
                run = len(m) - (int(low[-1]) + 1 if low.size else 0)
                slow = m[len(m) - run :].max() / run < 0.1
                label = Gesture.TOUCH if run >= 60 or slow else Gesture.TAP
            p = np.full(len(LABELS), 0.02)
            p[LABELS.index(label.value)] = 0.92
            out[i] = p
        return out


def run(detector: GestureDetector, force_n: np.ndarray) -> list[GestureEvent]:
    events: list[GestureEvent] = []
    for i, f in enumerate(force_n):
        events.extend(detector.push(i / FS_HZ, f))
    return events


def signal(duration_s: float, rng: np.random.Generator, noise_n: float = 0.05) -> np.ndarray:
    n = int(duration_s * FS_HZ)
    return rng.normal(0.0, noise_n, (n, 3)) + OFFSET_N


def add_contact(f: np.ndarray, t0_s: float, rise_s: float, hold_s: float, force_n: float) -> None:
    """Raised-cosine rise, hold and fall of ``force_n`` along -z from ``t0_s`` (in place)."""
    t = np.arange(f.shape[0]) / FS_HZ - t0_s
    up = 0.5 * (1 - np.cos(np.pi * np.clip(t / rise_s, 0, 1)))
    down = 1 - 0.5 * (1 - np.cos(np.pi * np.clip((t - rise_s - hold_s) / rise_s, 0, 1)))
    f[:, 2] -= force_n * up * down


def non_revision(events: list[GestureEvent]) -> list[GestureEvent]:
    return [e for e in events if not e.revision]


def test_a_clean_touch_gives_exactly_one_onset_and_one_offset() -> None:
    f = signal(3.0, np.random.default_rng(1))
    add_contact(f, 1.0, rise_s=0.15, hold_s=1.0, force_n=5.0)
    events = run(GestureDetector(RuleClassifier()), f)
    assert [(e.kind, e.gesture) for e in events] == [
        ("onset", Gesture.TOUCH),
        ("offset", Gesture.TOUCH),
    ]
    onset, offset = events
    assert 1.0 < onset.t_s < 1.1
    assert 2.3 < offset.t_s < 2.5
    assert 0.0 < onset.confidence <= 1.0


def test_a_tap_that_outlasts_a_tap_is_revised_to_a_touch_at_one_instant() -> None:
    f = signal(3.0, np.random.default_rng(2))
    add_contact(f, 1.0, rise_s=0.01, hold_s=0.8, force_n=4.0)  # a fast start, then held
    events = run(GestureDetector(RuleClassifier()), f)
    kinds = [(e.kind, e.gesture, e.revision) for e in events]
    assert kinds == [
        ("onset", Gesture.TAP, False),
        ("offset", Gesture.TAP, True),
        ("onset", Gesture.TOUCH, True),
        ("offset", Gesture.TOUCH, False),
    ]
    assert events[1].t_s == events[2].t_s
    assert events[0].t_s < events[1].t_s <= events[0].t_s + 0.2


def test_a_short_tap_stays_a_tap() -> None:
    f = signal(2.0, np.random.default_rng(3))
    add_contact(f, 1.0, rise_s=0.015, hold_s=0.0, force_n=3.0)
    events = run(GestureDetector(RuleClassifier()), f)
    assert [(e.kind, e.gesture) for e in events] == [
        ("onset", Gesture.TAP),
        ("offset", Gesture.TAP),
    ]
    assert events[0].t_s < 1.06


def test_noise_and_drift_alone_give_no_event() -> None:
    rng = np.random.default_rng(4)
    f = signal(20.0, rng, noise_n=0.1)
    # A random-walk drift of 0.5 N std after 60 s (a resting UR e-Series drifts less).
    f += np.cumsum(rng.normal(0, 0.5 / math.sqrt(60 * FS_HZ), f.shape), axis=0)
    detector = GestureDetector(RuleClassifier())
    assert run(detector, f) == []
    assert detector.current is Gesture.NO_CONTACT


def test_a_re_zero_during_a_taps_ringing_does_not_leave_the_detector_deaf() -> None:
    # A tap rings the tool at 100 Hz (3 N) for 0.8 s. The classifier's 10 ms mean sees no
    # contact in it while the gate's 4 ms low-pass swings by about a newton, holding the gate
    # on: the detector re-zeroes. A baseline taken from one instant of the ringing is up to a
    # newton off the force at rest, so the rest after it reads as a steady touch for good,
    # and a real touch two seconds later gets no onset.
    f = signal(4.5, np.random.default_rng(11))
    add_contact(f, 1.0, rise_s=0.01, hold_s=0.0, force_n=5.0)
    t = np.arange(f.shape[0]) / FS_HZ
    ringing = (t >= 1.03) & (t < 1.83)
    f[ringing, 1] += 3.0 * np.sin(2 * np.pi * 100.0 * t[ringing])
    add_contact(f, 3.0, rise_s=0.15, hold_s=0.5, force_n=5.0)
    detector = GestureDetector(RuleClassifier())
    events = run(detector, f)
    late = [(e.kind, e.gesture) for e in events if e.t_s >= 1.9]
    assert late == [("onset", Gesture.TOUCH), ("offset", Gesture.TOUCH)]
    assert 3.0 <= events[-2].t_s < 3.1
    assert detector.current is Gesture.NO_CONTACT


def test_current_and_reset() -> None:
    f = signal(2.0, np.random.default_rng(5))
    add_contact(f, 1.0, rise_s=0.15, hold_s=2.0, force_n=5.0)
    detector = GestureDetector(RuleClassifier())
    run(detector, f)
    assert detector.current is Gesture.TOUCH
    assert detector.last_probabilities.shape == (len(LABELS),)
    assert math.isclose(float(detector.last_probabilities.sum()), 1.0)
    detector.reset()
    assert detector.current is Gesture.NO_CONTACT
    assert run(detector, signal(1.0, np.random.default_rng(6))) == []


def test_a_six_axis_wrench_uses_its_forces() -> None:
    f = signal(3.0, np.random.default_rng(7))
    add_contact(f, 1.0, rise_s=0.15, hold_s=1.0, force_n=5.0)
    wrench = np.concatenate([f, np.full_like(f, 3.0)], axis=1)  # large torques are ignored
    assert run(GestureDetector(RuleClassifier()), wrench) == run(
        GestureDetector(RuleClassifier()), f
    )


def test_bad_samples_raise() -> None:
    detector = GestureDetector(RuleClassifier())
    detector.push(0.0, np.zeros(3))
    with pytest.raises(DetectorInputError):
        detector.push(0.002, np.array([0.0, math.nan, 0.0]))
    with pytest.raises(DetectorInputError):
        detector.push(0.0, np.zeros(3))  # time went back
    with pytest.raises(DetectorInputError):
        detector.push(0.004, np.zeros(4))


def test_config_validates_its_ranges() -> None:
    with pytest.raises(ParameterError):
        DetectorConfig(contact_on_n=0.2, contact_off_n=0.4)
    with pytest.raises(ParameterError):
        DetectorConfig(hop_s=0.0)
    with pytest.raises(ParameterError):
        GestureDetector(RuleClassifier(), revise_p=1.5)


class WrenchRuleClassifier(RuleClassifier):
    """The same rule on the force of a model that also takes the torques."""

    input_channels = 6

    def predict_proba(self, windows_sensor_n: np.ndarray) -> np.ndarray:
        assert windows_sensor_n.shape[2] == 6
        return super().predict_proba(windows_sensor_n[:, :, :3])


def test_a_force_and_torque_model_needs_the_whole_wrench() -> None:
    f = signal(3.0, np.random.default_rng(8))
    add_contact(f, 1.0, rise_s=0.15, hold_s=1.0, force_n=5.0)
    wrench = np.concatenate([f, 0.1 * f[:, ::-1]], axis=1)
    detector = GestureDetector(WrenchRuleClassifier())
    assert [(e.kind, e.gesture) for e in run(detector, wrench)] == [
        ("onset", Gesture.TOUCH),
        ("offset", Gesture.TOUCH),
    ]
    assert detector.window_sensor_n().shape == (300, 6)
    with pytest.raises(DetectorInputError, match="6 values"):
        detector.push(10.0, np.zeros(3))


def test_the_shipped_model_gives_one_gesture_for_a_simulated_touch() -> None:
    """A 6 N touch through the tool's resonance, on sensor noise, drift and arm vibration:
    one onset and one offset, the final guess a touch, revisions paired at one instant."""
    from perception.touch import (
        BackgroundParams,
        HoldStyle,
        TouchParams,
        TransmissionParams,
        no_contact,
        touch,
        transmit,
    )

    torch.set_num_threads(1)
    rng = np.random.default_rng(2)
    trace = touch(TouchParams(6.0, 1.5, (0.0, 0.0, -1.0), (0.0, 0.0, 0.12), HoldStyle()), rng)
    contact = np.zeros((1500, 6))
    contact[500 : 500 + trace.t_s.size] = trace.wrench_sensor()
    reading = transmit(contact, TransmissionParams(25.0, 0.08)) + no_contact(
        1500, BackgroundParams(), rng
    )
    events = run(GestureDetector.default(), reading)
    plain = non_revision(events)
    assert [e.kind for e in plain] == ["onset", "offset"]
    assert 1.0 <= plain[0].t_s <= 1.1 and 2.5 <= plain[1].t_s <= 2.7
    assert plain[1].gesture is Gesture.TOUCH
    revisions = [e for e in events if e.revision]
    assert len(revisions) % 2 == 0
    for off, on in zip(revisions[::2], revisions[1::2], strict=True):
        assert (off.kind, on.kind) == ("offset", "onset") and off.t_s == on.t_s


def test_a_known_zero_baseline_keeps_one_noisy_first_sample_from_looking_like_a_grab() -> None:
    """The loop resets the detector when the compensation gets a new load: the contact is then
    zero-mean noise. Taking its first sample (here a 0.68 N outlier, 4.5 noise std) as the
    baseline made every later sample a step against it, which the network read as a grab;
    given the known zero baseline, the same signal gives no event."""
    torch.set_num_threads(1)
    detector = GestureDetector.default()
    for seed in range(3):
        f = np.random.default_rng(seed).normal(0.0, 0.15, (1000, 3))
        f[0] = (0.37, 0.50, -0.25)
        detector.reset()
        assert run(detector, f) != []  # the first sample as the baseline: a false contact
        detector.reset(baseline_n=(0.0, 0.0, 0.0))
        assert run(detector, f) == []
    detector.reset(baseline_n=(1.0, -2.0, 0.5))
    detector.push(0.0, np.array([0.1, 0.2, 0.3]))
    window = detector.window_sensor_n()  # padded with the baseline, the sample last
    np.testing.assert_array_equal(window[:-1], np.tile([1.0, -2.0, 0.5], (len(window) - 1, 1)))
    np.testing.assert_allclose(window[-1], [0.1, 0.2, 0.3], rtol=1e-6)
    with pytest.raises(DetectorInputError, match="baseline_n"):
        detector.reset(baseline_n=(0.0, math.nan, 0.0))


def test_a_noisy_sensor_after_a_reset_opens_no_contact_and_learns_its_noise() -> None:
    """A UR5e's wrist sensor with 0.28 N of noise per axis and a 0.3 N residual of the new load
    model, right after the loop's reset: the gate must start deaf and learn this noise.
    Thresholds starting at the bare floors (0.3 / 0.2 N) would never learn it: the noise's
    low-passed magnitude stays above the off threshold, and the noise itself would open a
    contact that never ends (sampled takers would freeze in transport_paused)."""
    torch.set_num_threads(1)
    detector = GestureDetector.default()
    for seed in range(3):
        f = np.random.default_rng(seed).normal(0.0, 0.28, (1500, 3)) + (0.0, 0.3, 0.0)
        detector.reset(baseline_n=(0.0, 0.0, 0.0))
        assert run(detector, f) == []
        assert not detector.in_contact
    # A real push on that sensor is still found: 3 N for half a second.
    f = np.random.default_rng(9).normal(0.0, 0.28, (2000, 3))
    f[1500:1750] += (3.0, 0.0, 0.0)
    detector.reset(baseline_n=(0.0, 0.0, 0.0))
    onsets = [e for e in run(detector, f) if e.kind == "onset" and not e.revision]
    assert len(onsets) == 1 and 3.0 <= onsets[0].t_s <= 3.1
