"""How the detector changes its mind between touch, grab and slip, and its ring buffer.

The classifier here reads a marker in the window: a contact force above 0.25 N at the window's
end is a touch, unless the end's x force is above 1 N, which makes grab the most likely
gesture. A one-hop blip of grab must not revise a touch; a lasting lead must, once.
"""

from __future__ import annotations

import numpy as np

from perception.detector import GestureDetector
from perception.gestures import LABELS, Gesture, GestureEvent

FS_HZ = 500.0
TOUCH_P = np.array([0.02, 0.02, 0.92, 0.02, 0.02])
GRAB_P = np.array([0.02, 0.02, 0.30, 0.64, 0.02])  # grab leads touch by 0.34


class MarkerClassifier:
    window_samples = 300
    sample_rate_hz = FS_HZ

    def predict_proba(self, windows_sensor_n: np.ndarray) -> np.ndarray:
        out = np.zeros((windows_sensor_n.shape[0], len(LABELS)))
        for i, w in enumerate(windows_sensor_n):
            end = w[-5:].mean(axis=0)
            if np.linalg.norm(end) < 0.25:
                out[i, LABELS.index(Gesture.NO_CONTACT.value)] = 1.0
            else:
                out[i] = GRAB_P if end[0] > 1.0 else TOUCH_P
        return out


def touch_with_marker(marker_s: tuple[float, float]) -> np.ndarray:
    """2.5 s: a 4 N push along -z from 0.5 s to 2.0 s, with +1.5 N along x during marker_s."""
    rng = np.random.default_rng(3)
    n = int(2.5 * FS_HZ)
    t = np.arange(n) / FS_HZ
    f = rng.normal(0.0, 0.03, (n, 3))
    f[:, 2] -= 4.0 * np.clip((t - 0.5) / 0.05, 0, 1) * (t < 2.0)
    f[:, 0] += 1.5 * ((t >= marker_s[0]) & (t < marker_s[1]))
    return f


def run(force_n: np.ndarray) -> list[GestureEvent]:
    detector = GestureDetector(MarkerClassifier())
    events: list[GestureEvent] = []
    for i, f in enumerate(force_n):
        events.extend(detector.push(i / FS_HZ, f))
    return events


def onsets(events: list[GestureEvent]) -> list[Gesture]:
    return [e.gesture for e in events if e.kind == "onset"]


def test_a_one_hop_blip_of_grab_does_not_revise_a_touch() -> None:
    events = run(touch_with_marker((1.0, 1.012)))  # 6 samples: one hop sees it
    assert onsets(events) == [Gesture.TOUCH]
    assert [e.kind for e in events] == ["onset", "offset"]


def test_a_lasting_lead_of_grab_revises_the_touch_once() -> None:
    events = run(touch_with_marker((1.0, 2.0)))  # grab leads from 1.0 s to the end
    assert onsets(events) == [Gesture.TOUCH, Gesture.GRAB]
    assert events[-1].kind == "offset" and events[-1].gesture is Gesture.GRAB
    revision = [e for e in events if e.revision]
    assert [(e.kind, e.gesture) for e in revision] == [
        ("offset", Gesture.TOUCH),
        ("onset", Gesture.GRAB),
    ]
    assert revision[0].t_s == revision[1].t_s
    # Not on the first hop of the lead (the smoothing), but well within the lead's first 300 ms.
    assert 1.02 < revision[0].t_s < 1.3


def test_the_window_is_the_last_samples_oldest_first() -> None:
    detector = GestureDetector(MarkerClassifier())
    f = np.random.default_rng(8).normal(0.0, 0.05, (437, 3))
    for i, row in enumerate(f):
        detector.push(i / FS_HZ, row)
    np.testing.assert_array_equal(detector.window_sensor_n(), f[-300:].astype(np.float32))
