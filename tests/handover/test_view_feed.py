"""The live viewer's feed: frames at display rate, never a wait, and the episode unchanged."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader

from handover.episode import EpisodeOptions, run_episode
from handover.record.cycle import CycleRecord
from handover.view.feed import EVERY_CYCLES, PIPE_BUF, FeedReader, ViewerFeed, frame_from_payload
from handover.world.scenario import load_scenario
from perception.gestures import Gesture, GestureEvent

#: Summary keys measured on the wall clock (they differ between any two runs).
COMPUTE_KEYS = {"cycle_time_us", "cycle_cpu_us", "rtf", "out_dir"}


def _record(k: int, **changes: Any) -> CycleRecord:
    fields: dict[str, Any] = {
        "t_s": 0.002 * k,
        "q_rad": np.full(6, 0.01 * k),
        "dq_rad_s": np.zeros(6),
        "q_cmd_rad": np.zeros(6),
        "wrench_raw_sensor": np.zeros(6),
        "wrench_contact_sensor": np.zeros(6),
        "force_contact_base_n": np.array([0.5, 0.0, -1.0]),
        "held_mass_kg": 0.5,
        "gripper": "closed",
        "gripper_opening": 0.0,
        "gripper_cmd_closed": True,
        "compute_us": 100.0,
    }
    fields.update(changes)
    return CycleRecord(**fields)


def test_every_16th_cycle_arrives_as_a_complete_frame() -> None:
    read_fd, write_fd = os.pipe()
    feed, reader = ViewerFeed(write_fd), FeedReader(read_fd)
    gate = {"release": False, "lift_n": 1.2, "pull_n": 0.4}
    truth = {"actions": ["grab"], "holding": False, "object_attached": True}
    frames = []
    for k in range(5 * EVERY_CYCLES):
        record = _record(k, truth=truth)  # the simulated world sets its truth every cycle
        if k == 3:
            record = _record(k, chart_state="engaged", truth=truth)
        elif k == 5:
            events = (GestureEvent(0.008, "onset", Gesture.GRAB, 0.9),)
            record = _record(k, events=events, truth=truth)
        elif k == 20:
            probabilities = {"grab": 0.7, "touch": 0.3}
            record = _record(k, gate=gate, probabilities=probabilities, truth=truth)
        feed.write(record)
        frames += [frame_from_payload(p) for kind, p in reader.read(0.0) if kind == "frame"]
    feed.close()
    assert feed.sent == 5 and feed.dropped == 0
    assert [f.t_s for f in frames] == [0.002 * k for k in range(0, 5 * EVERY_CYCLES, 16)]
    first, later = frames[0], frames[2]
    assert first.chart_state == "" and first.gesture == "no_contact"
    # What was written on one cycle only is still there 12 and 28 cycles later.
    assert later.chart_state == "engaged" and later.gesture == "grab"
    assert later.gate == gate and later.probabilities == {"grab": 0.7, "touch": 0.3}
    assert later.truth == truth and later.q_rad == tuple(np.full(6, 0.32).tolist())
    assert frames[1].gate is None  # cycle 16: before the gate's first reading
    os.close(read_fd)


def test_a_viewer_that_lags_or_is_gone_never_stops_the_loop() -> None:
    read_fd, write_fd = os.pipe()
    feed = ViewerFeed(write_fd, every_cycles=1)
    for k in range(2000):  # ~900 B a frame: the 64 KiB pipe fills after ~70 frames
        feed.write(_record(k))
    assert feed.sent > 0 and feed.dropped > 1000
    assert feed.sent + feed.dropped == 2000
    os.close(read_fd)  # the viewer is gone
    for k in range(10):
        feed.write(_record(k))
    assert feed.send("log", "/nowhere.mcap", timeout_s=0.1) is False
    feed.close()
    feed.close()


def test_a_frame_fits_in_one_atomic_pipe_write() -> None:
    read_fd, write_fd = os.pipe()
    feed = ViewerFeed(write_fd)
    busy_truth = {"actions": ["grab", "take_load", "pull"], "holding": True, "take_start_s": 5.0}
    gate = {f"field_{i}": float(i) / 3 for i in range(12)}
    feed.write(_record(0, truth=busy_truth, gate=gate, chart_state="releasing"))
    chunk = os.read(read_fd, 1 << 16)
    assert 0 < len(chunk) <= PIPE_BUF
    assert feed.dropped == 0
    feed.close()
    os.close(read_fd)


def _messages(path: Path) -> list[tuple[str, int, Any]]:
    """Every message of a log, decoded; /cycle without its wall-clock compute time."""
    out = []
    with path.open("rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages(log_time_order=False):
            body = json.loads(message.data)
            if channel.topic == "/cycle":
                body.pop("compute_us")
            out.append((channel.topic, message.log_time, body))
    return out


def _summary(summary: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in summary.items() if k not in COMPUTE_KEYS}


def test_the_viewer_feed_leaves_the_episode_bit_for_bit_the_same(tmp_path: Path) -> None:
    """The same seed with and without a feed: the same summary and log, compute times
    apart. The feed's reader never reads, so the pipe fills and frames are dropped: the
    worst a viewer can do. (The cooperative episode up to the release and the retreat.)"""
    scenario = dataclasses.replace(load_scenario("cooperative"), time_limit_s=6.0)
    plain = run_episode(scenario, EpisodeOptions(out_dir=tmp_path / "plain", progress=False))
    read_fd, write_fd = os.pipe()
    feed = ViewerFeed(write_fd)
    try:
        options = EpisodeOptions(out_dir=tmp_path / "viewed", progress=False, viewer=feed)
        viewed = run_episode(scenario, options)
    finally:
        feed.close()
        os.close(read_fd)
    assert feed.sent > 10 and feed.dropped > 0
    assert _summary(viewed) == _summary(plain)
    assert viewed["release_latency_s"] is not None
    a = _messages(tmp_path / "plain" / "episode.mcap")
    b = _messages(tmp_path / "viewed" / "episode.mcap")
    assert len(a) == len(b) > 5_000
    assert a == b
