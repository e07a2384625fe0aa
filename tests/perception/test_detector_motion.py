"""The detector's motion state: a still arm's is the still-arm detector; a moving arm's
raises the gate by the force the motion explains, and bad motion input is refused."""

from __future__ import annotations

import numpy as np
import pytest

from perception.dataset import generate_recording, subject_for
from perception.detector import DetectorInputError, GestureDetector
from perception.gestures import Gesture
from perception.motion import MotionResidual, MotionResidualConfig


def _events(detector: GestureDetector, rec, motion) -> list:  # type: ignore[no-untyped-def]
    detector.reset()
    out = []
    for i, (t, w) in enumerate(zip(rec.t_s.tolist(), rec.wrench_sensor, strict=True)):
        out.extend(detector.push(t, w[:3], None if motion is None else motion[i]))
    return out


def test_a_still_arms_motion_state_changes_nothing() -> None:
    rec = generate_recording(
        subject_for(0, 5), np.random.default_rng(3), duration_s=12.0, gap_s=(0.5, 1.0)
    )
    detector = GestureDetector.default()
    still = np.zeros((len(rec), 4))
    forces_only = _events(detector, rec, None)
    assert any(e.kind == "onset" for e in forces_only)
    assert _events(detector, rec, still) == forces_only
    assert detector.explained_n == 0.0


def test_the_explained_force_follows_the_motion_and_decays_after_it() -> None:
    cfg = MotionResidualConfig(per_inertial_n=0.25, per_speed_n=1.0, decay_s=1.0)
    residual = MotionResidual(cfg, dt_s=0.002)
    assert residual.update(0.0, 0.0, 0.0, 0.0) == 0.0
    moving = residual.update(0.6, 0.0, 0.8, 0.3)  # 1 N of inertial force at 0.3 m/s
    assert moving == pytest.approx(0.25 * 1.0 + 1.0 * 0.3)
    for _ in range(500):  # 1 s at rest: one time constant
        after = residual.update(0.0, 0.0, 0.0, 0.0)
    assert after == pytest.approx(moving * np.exp(-1.0), rel=1e-3)


def test_a_push_below_the_explained_force_is_no_onset_and_above_it_is() -> None:
    detector = GestureDetector.default()
    detector.reset(baseline_n=(0.0, 0.0, 0.0))
    rng = np.random.default_rng(0)
    motion = [1.0, 0.0, 0.0, 0.4]  # explains 0.25 + 0.4 = 0.65 N
    t = 0.0
    events = []
    for k in range(3000):  # 6 s: the noise is learnt; a 0.5 N step arrives at 3 s, 1.5 N at 4.5 s
        t = k * 0.002
        level = 0.0 if t < 3.0 else (0.5 if t < 4.5 else 1.5)
        f = rng.normal(0.0, 0.05, 3) + np.array([level, 0.0, 0.0])
        events.extend((t, e) for e in detector.push(t, f, motion))
    onsets = [(t, e) for t, e in events if e.kind == "onset"]
    assert detector.explained_n == pytest.approx(0.65)
    assert onsets and all(t >= 4.5 for t, _ in onsets)
    assert onsets[0][0] <= 4.5 + 0.2  # a bare step: the network takes a hop or a few
    assert detector.current is not Gesture.NO_CONTACT


@pytest.mark.parametrize("motion", [[0.0, 0.0, 0.0], [0.0, float("nan"), 0.0, 0.1]])
def test_a_malformed_motion_state_is_refused(motion: list[float]) -> None:
    detector = GestureDetector.default()
    with pytest.raises(DetectorInputError):
        detector.push(0.0, np.zeros(3), motion)
