"""The timeline PNG: written, non-trivial, and drawn from what the log holds."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import matplotlib.image as mpimg
import numpy as np
import pytest

from handover.record.cycle import CycleRecord
from handover.record.reader import read_episode
from handover.record.timeline import plot_timeline
from handover.record.writer import EpisodeRecorder
from perception.gestures import LABELS, Gesture, GestureEvent

PERIOD_S = 0.002


def _handover_episode(path: Path, duration_s: float = 6.0, summary: bool = True) -> Path:
    """A plausible synthetic handover: present, a tap, a grab with load, release."""
    rng = np.random.default_rng(11)
    n = int(duration_s / PERIOD_S)
    t_tap, t_grab, t_take, t_release = 2.0, 3.0, 3.4, 3.6
    schedule = {
        0.0: "idle",
        0.3: "acquire",
        0.8: "transport",
        1.6: "present",
        t_release: "release",
        4.4: "retreat",
        5.5: "done",
    }
    states = {round(k / PERIOD_S): v for k, v in schedule.items()}
    gravity_sensor = np.array([0.0, 0.0, -7.85, 0.1, -0.05, 0.0])
    with EpisodeRecorder(path) as rec:
        rec.write_metadata({"scenario": {"name": "synthetic_hesitant"}})
        for k in range(n):
            t = k * PERIOD_S
            contact = np.zeros(6)
            if t_tap <= t < t_tap + 0.08:
                contact[0] = 6.0
            if t >= t_grab and t < t_release + 0.3:
                contact[1] = 8.0 * min(1.0, (t - t_grab) / 0.2)
                contact[2] = 7.85 * float(np.clip((t - t_take) / 0.3, 0.0, 1.0))
            contact[:3] += rng.normal(0, 0.15, 3)
            raw = gravity_sensor + contact
            probs = None
            if k % 25 == 0:
                p = np.full(len(LABELS), 0.02)
                if t_tap <= t < t_tap + 0.3:
                    p[LABELS.index("tap")] = 0.9
                elif t >= t_grab + 0.1 and t < t_release + 0.3:
                    p[LABELS.index("grab")] = 0.9
                else:
                    p[0] = 0.9
                probs = dict(zip(LABELS, (p / p.sum()).tolist(), strict=True))
            events: tuple[GestureEvent, ...] = ()
            if k == round((t_tap + 0.06) / PERIOD_S):
                events = (GestureEvent(t_tap, "onset", Gesture.TAP, 0.9),)
            if k == round((t_tap + 0.3) / PERIOD_S):
                events = (GestureEvent(t_tap + 0.08, "offset", Gesture.TAP, 0.9),)
            if k == round((t_grab + 0.15) / PERIOD_S):
                events = (GestureEvent(t_grab, "onset", Gesture.GRAB, 0.95),)
            if k == round((t_release + 0.4) / PERIOD_S):
                events = (GestureEvent(t_release + 0.3, "offset", Gesture.GRAB, 0.9),)
            closed = t < t_release
            opening = 0.0 if closed else float(min(1.0, (t - t_release) / 0.4))
            gripper = "closed" if closed else ("open" if opening >= 1.0 else "opening")
            rec.write(
                CycleRecord(
                    t_s=t,
                    q_rad=np.zeros(6),
                    dq_rad_s=np.zeros(6),
                    q_cmd_rad=np.zeros(6),
                    wrench_raw_sensor=raw,
                    wrench_contact_sensor=contact,
                    force_contact_base_n=contact[:3],
                    held_mass_kg=0.8,
                    gripper=gripper,
                    gripper_opening=opening,
                    gripper_cmd_closed=closed,
                    compute_us=120.0,
                    chart_state=states.get(k),
                    probabilities=probs,
                    events=events,
                )
            )
        if summary:
            rec.write_metadata(
                {
                    "summary": {
                        "outcome": "released",
                        "t_take_start": t_take,
                        "t_release_cmd": t_release,
                        "t_released": t_release + 0.4,
                    }
                }
            )
    return path


def _pixels(path: Path) -> np.ndarray:
    return np.asarray(mpimg.imread(path))


def test_timeline_png_is_written_and_not_blank(tmp_path: Path) -> None:
    log = read_episode(_handover_episode(tmp_path / "episode.mcap"))
    out = plot_timeline(log, tmp_path / "plots" / "timeline.png")
    assert out.exists() and out.stat().st_size > 50_000
    pixels = _pixels(out)
    assert pixels.shape[0] > 600 and pixels.shape[1] > 1000
    assert pixels[..., :3].std() > 0.1  # far from a blank or single-colour image
    # the stacked probability bands put the gesture colours on the figure
    grab_rgb = np.array([0x1A, 0x96, 0x41]) / 255.0
    near_grab = np.all(np.abs(pixels[..., :3] - grab_rgb) < 0.02, axis=-1)
    assert near_grab.sum() > 1_000


def test_timeline_without_summary_uses_the_gripper_command(tmp_path: Path) -> None:
    log = read_episode(_handover_episode(tmp_path / "e.mcap", duration_s=4.5, summary=False))
    assert log.summary == {}
    out = plot_timeline(log, tmp_path / "t.png", title="no summary")
    assert _pixels(out)[..., :3].std() > 0.1


def test_timeline_of_an_empty_log_still_draws(tmp_path: Path) -> None:
    with EpisodeRecorder(tmp_path / "empty.mcap"):
        pass
    out = plot_timeline(read_episode(tmp_path / "empty.mcap"), tmp_path / "empty.png")
    assert out.stat().st_size > 0


@pytest.fixture(autouse=True)
def _close_figures() -> None:
    import matplotlib.pyplot as plt

    yield  # type: ignore[misc]
    plt.close("all")


def test_the_probabilities_fade_only_where_no_gesture_is_reported() -> None:
    """Faded: before the first onset and between an offset and the next onset. A revision
    (offset of the guess and onset of the revision at one instant) leaves no gap."""
    from handover.record.timeline import idle_spans

    events = [
        GestureEvent(1.0, "onset", Gesture.TAP),
        GestureEvent(1.2, "offset", Gesture.TAP, revision=True),
        GestureEvent(1.2, "onset", Gesture.TOUCH, revision=True),
        GestureEvent(2.0, "offset", Gesture.TOUCH),
        GestureEvent(3.0, "onset", Gesture.GRAB),
    ]
    assert idle_spans(events, 5.0) == [(0.0, 1.0), (2.0, 3.0)]
    assert idle_spans(events[:4], 5.0) == [(0.0, 1.0), (2.0, 5.0)]
    assert idle_spans([], 5.0) == [(0.0, 5.0)]


def _quiet_cycle(t_s: float, **fields: Any) -> CycleRecord:
    """A cycle of an arm at rest holding a 0.5 kg object, nothing touching; ``fields`` add
    the chart state, the gate's verdict or the simulator's truth."""
    return CycleRecord(
        t_s=t_s,
        q_rad=np.zeros(6),
        dq_rad_s=np.zeros(6),
        q_cmd_rad=np.zeros(6),
        wrench_raw_sensor=np.zeros(6),
        wrench_contact_sensor=np.zeros(6),
        force_contact_base_n=np.zeros(3),
        held_mass_kg=0.5,
        gripper="closed",
        gripper_opening=0.0,
        gripper_cmd_closed=True,
        compute_us=100.0,
        **fields,
    )


def _gate_episode(path: Path) -> Path:
    """Two stays in engaged (0.1 s each, 0.3 s apart) with the gate's verdicts, and the
    controller's thresholds in the setup metadata, as run_episode writes them."""
    from behaviors.config import ControllerConfig
    from behaviors.release_gate import GateInputs, release_gate

    config = ControllerConfig()
    with EpisodeRecorder(path) as rec:
        rec.write_metadata({"setup": {"controller": dataclasses.asdict(config)}})
        for k in range(400):
            t = k * PERIOD_S
            engaged = 100 <= k < 150 or 300 <= k < 350
            gate = None
            if engaged:
                lift = 0.05 * (k % 100)  # 0 -> 2.45 N over each stay
                inputs = GateInputs(True, 0.5, lift, 0.2, 0.0)
                gate = release_gate(inputs, config.gate).as_dict()
            rec.write(
                _quiet_cycle(t, chart_state="engaged" if k in (100, 300) else None, gate=gate)
            )
    return path


def test_the_gate_row_shows_each_stay_in_engaged_against_the_thresholds(tmp_path: Path) -> None:
    from handover.record.timeline import gate_series

    log = read_episode(_gate_episode(tmp_path / "gate.mcap"))
    series = gate_series(log)
    t, lift = series["t_s"], series["lift_n"]
    assert len(t) == 101 and np.isnan(t[50]) and np.isnan(lift[50])  # one break between stays
    assert lift[49] == pytest.approx(2.45) and lift[51] == pytest.approx(0.0)
    assert np.nanmax(series["condition"]) == 1.0  # the lift passed min_lift_n (2 N) in each
    with_gate = _pixels(plot_timeline(log, tmp_path / "with.png"))
    plain = read_episode(_handover_episode(tmp_path / "plain.mcap", duration_s=1.0))
    without = _pixels(plot_timeline(plain, tmp_path / "without.png"))
    assert with_gate.shape[0] > without.shape[0] + 200  # the zoomed fifth row


def test_a_kept_episode_still_marks_the_take_start_from_the_truth(tmp_path: Path) -> None:
    """A kept episode's summary has no take start (no release to measure it against); the
    simulator's truth in the log still has it, and the person's take is what to look at."""
    from handover.record.timeline import _release_instants

    with EpisodeRecorder(tmp_path / "kept.mcap") as rec:
        for k in range(20):
            take = 0.02 if k >= 10 else None
            rec.write(
                _quiet_cycle(
                    k * PERIOD_S, truth={"holding": take is not None, "take_start_s": take}
                )
            )
        rec.write_metadata({"summary": {"outcome": "kept", "t_take_start": None}})
    instants = _release_instants(read_episode(tmp_path / "kept.mcap"))
    assert instants == {"t_take_start": pytest.approx(0.02)}
