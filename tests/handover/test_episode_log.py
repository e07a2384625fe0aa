"""A demo's files: episode.mcap reads back with every topic and the summary's decisions in
order, the timeline PNG is drawn, and a replay of the log reproduces the decisions."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from handover.cli import main
from handover.record.reader import EpisodeLog, read_episode
from handover.replay import replay_episode

SUMMARY_KEYS = {
    "scenario",
    "outcome",
    "expected",
    "passed",
    "t_presented",
    "t_take_start",
    "t_release_cmd",
    "t_released",
    "release_latency_s",
    "max_contact_force_n",
    "cycle_time_us",
    "rtf",
    "events",
    "states",
}


@pytest.fixture(scope="module")
def cooperative(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, EpisodeLog, Path]:
    out = tmp_path_factory.mktemp("cooperative")
    capture = out / "stdout.json"
    with capture.open("w") as fh, contextlib.redirect_stdout(fh):
        code = main(["demo", "--scenario", "cooperative", "--json", "--out", str(out)])
    assert code == 0
    summary = json.loads(capture.read_text())
    return summary, read_episode(out / "episode.mcap"), out


def test_demo_json_has_the_summary_keys(cooperative: tuple[dict, EpisodeLog, Path]) -> None:
    summary, _, out = cooperative
    assert SUMMARY_KEYS <= set(summary)
    assert set(summary["cycle_time_us"]) == {"p50", "p99", "max"}
    assert json.loads((out / "summary.json").read_text()) == summary


def test_every_topic_is_there_at_its_rate(cooperative: tuple[dict, EpisodeLog, Path]) -> None:
    summary, log, _ = cooperative
    counts = log.topic_counts
    n = counts["/joint_states"]
    assert n > 1000
    for topic in ("/wrench/raw", "/wrench/contact", "/cycle"):
        assert counts[topic] == n
    assert np.all(np.diff(log.t_s) > 0)
    assert log.t_s[-1] == pytest.approx(summary["duration_s"], abs=0.01)
    assert 0 < counts["/gesture/probabilities"] < n / 2  # on detector hops only
    for topic in ("/gripper", "/gesture/events", "/chart/state", "/release_gate", "/truth"):
        assert 0 < counts[topic] < n, topic


def test_states_and_events_are_the_summarys_in_order(
    cooperative: tuple[dict, EpisodeLog, Path],
) -> None:
    summary, log, _ = cooperative
    assert log.state_names == [s["state"] for s in summary["states"]]
    assert [round(t, 4) for t, _ in log.states] == [s["t"] for s in summary["states"]]
    assert [(e.kind, e.gesture.value, e.revision) for e in log.events] == [
        (e["kind"], e["gesture"], e["revision"]) for e in summary["events"]
    ]


def test_the_release_is_in_the_log(cooperative: tuple[dict, EpisodeLog, Path]) -> None:
    summary, log, out = cooperative
    assert summary["outcome"] == "released"
    t_release = summary["t_release_cmd"]
    entered = {state: t for t, state in reversed(log.states)}
    assert entered["releasing"] == pytest.approx(t_release, abs=1e-4)
    opened = log.gripper_t_s[~log.gripper_cmd_closed & (log.gripper_t_s > 1.0)]
    assert opened[0] == pytest.approx(t_release, abs=0.003)  # the command opens there
    assert log.gripper_state[-1] == "open"
    assert any(gate.get("release") for _, gate in log.gate)
    assert log.summary == json.loads((out / "summary.json").read_text())


def test_timeline_png_is_drawn(cooperative: tuple[dict, EpisodeLog, Path]) -> None:
    image = matplotlib.image.imread(cooperative[2] / "timeline.png")
    assert image.shape[0] > 400 and image.shape[1] > 600
    assert float(np.std(image[..., :3])) > 0.05  # not blank


@pytest.mark.parametrize("source", ["raw", "contact"])
def test_replay_reproduces_the_decisions(
    cooperative: tuple[dict, EpisodeLog, Path], source: str
) -> None:
    summary, _, out = cooperative
    replayed = replay_episode(out / "episode.mcap", source=source)  # type: ignore[arg-type]
    assert replayed["same_decisions"] is True
    assert replayed["outcome"] == summary["outcome"]
    assert replayed["events"] == summary["events"]
    assert replayed["t_release_cmd"] == summary["t_release_cmd"]
    assert replayed["release_latency_s"] == summary["release_latency_s"]


def test_replay_with_a_stricter_gate_releases_later(
    cooperative: tuple[dict, EpisodeLog, Path], tmp_path: Path
) -> None:
    summary, _, out = cooperative
    strict = tmp_path / "strict.toml"
    strict.write_text("[gate]\nmin_load_share = 0.6\nmin_pull_n = 30.0\ndwell_s = 0.1\n")
    replayed = replay_episode(out / "episode.mcap", config_path=strict)
    assert replayed["t_release_cmd"] is not None
    assert replayed["t_release_cmd"] > summary["t_release_cmd"]
    assert replayed["same_decisions"] is False


def test_replay_of_a_foreign_file_is_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bogus = tmp_path / "x.mcap"
    bogus.write_bytes(b"not an mcap file")
    assert main(["replay", str(bogus)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_classify_reads_an_episode_log_with_the_motion_its_detector_saw(
    cooperative: tuple[dict, EpisodeLog, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    summary, log, out = cooperative
    # The motion state is logged on every cycle the detector read, and moves in transport.
    assert len(log.motion_t_s) > 1000 and set(log.motion_t_s.tolist()) <= set(log.t_s.tolist())
    assert float(log.motion[:, 3].max()) > 0.1  # flange speed [m/s]
    capsys.readouterr()
    assert main(["classify", "--input", str(out / "episode.mcap"), "--json"]) == 0
    events = json.loads(capsys.readouterr().out)["events"]
    onsets = [(e["gesture"], e["revision"]) for e in events if e["kind"] == "onset"]
    episode = [(e["gesture"], e["revision"]) for e in summary["events"] if e["kind"] == "onset"]
    assert onsets == episode
