"""Stop signals on a running demo, as ``timeout``, systemd or a terminal send them: a safe stop,
a complete and replayable log, an ``interrupted`` summary and exit 128 + the signal; and a
SIGKILLed episode's log still read by ``handover replay``."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from handover.record.reader import read_episode

ROOT = Path(__file__).resolve().parents[2]

#: A person who holds on and never takes the object: the arm holds it for two minutes, so a
#: signal finds the gripper closed on the object, in a state the release gate watches.
LONG_GRAB = """\
name = "long_grab"
seed = 3
time_limit_s = 300.0
expect = "kept"

[payload]
mass_kg = 0.5

[handover]
position_m = [0.45, -0.35, 0.35]

[[taker.actions]]
at_s = 1.0
gesture = "grab"
force_n = 8.0
duration_s = 120.0
"""


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    env["MPLBACKEND"] = "Agg"
    return env


def _handover(*args: str) -> list[str]:
    return [sys.executable, "-m", "handover", *args]


def _start_demo(tmp_path: Path, out: Path) -> subprocess.Popen[str]:
    """A demo in its own process group (as a terminal or systemd runs it), once its arm holds
    the object out to the person who has grabbed it."""
    scenario = tmp_path / "long_grab.toml"
    scenario.write_text(LONG_GRAB)
    proc = subprocess.Popen(
        _handover("demo", "--scenario", str(scenario), "--out", str(out)),
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        env=_env(),
        start_new_session=True,
    )
    assert proc.stderr is not None
    for line in proc.stderr:
        if "-> engaged" in line:
            return proc
    proc.wait(timeout=60)
    raise AssertionError(f"the demo ended before engaging (exit {proc.returncode})")


def _group_gone(pgid: int, timeout_s: float = 10.0) -> bool:
    """True once no process of the group is left (the writer child included)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize(
    ("signum", "to_group", "code"),
    [
        (signal.SIGINT, True, 130),
        (signal.SIGTERM, True, 143),
        (signal.SIGTERM, False, 143),
    ],
    ids=["SIGINT-group", "SIGTERM-group", "SIGTERM-parent"],
)
def test_a_stop_signal_stops_safely_and_completes_log_and_summary(
    tmp_path: Path, signum: signal.Signals, to_group: bool, code: int
) -> None:
    out = tmp_path / "run"
    proc = _start_demo(tmp_path, out)
    (os.killpg if to_group else os.kill)(proc.pid, signum)
    assert proc.stderr is not None
    rest = proc.stderr.read()
    assert proc.wait(timeout=120) == code
    assert _group_gone(proc.pid), "a process of the demo (the log writer?) was left running"
    last = rest.strip().splitlines()[-1]
    assert last.startswith(f"handover demo: stopped by {signum.name} at t = ")
    assert str(out / "episode.mcap") in last and str(out / "summary.json") in last

    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "interrupted"
    assert summary["interrupted_by"] == signum.name
    # The chart's own safe stop took it (HandoverLoop.request_stop), holding the object.
    assert summary["final_state"] == "stopped" and summary["stop_reason"] == signum.name
    assert summary["outcome_at_stop"] == "kept"
    t_stop = summary["t_interrupted"]
    assert isinstance(t_stop, float) and t_stop > summary["t_presented"]

    with (out / "episode.mcap").open("rb") as stream:  # summary, index and footer written
        assert make_reader(stream).get_summary() is not None
    log = read_episode(out / "episode.mcap")
    assert log.end is None
    assert log.summary["outcome"] == "interrupted"
    assert "setup" in log.metadata
    assert log.duration_s >= t_stop
    # The object was held when the signal came: no open command from then on.
    standing = log.gripper_cmd_closed[log.gripper_t_s <= t_stop]
    assert standing.size and bool(standing[-1])
    assert bool(log.gripper_cmd_closed[log.gripper_t_s >= t_stop].all())
    if signum is not signal.SIGINT:
        return  # replayed once: the same log whatever the signal

    replay = subprocess.run(
        _handover("replay", str(out / "episode.mcap"), "--json"),
        capture_output=True,
        text=True,
        env=_env(),
        timeout=300,
    )
    assert replay.returncode == 0, replay.stderr
    replayed = json.loads(replay.stdout)
    assert replayed["recorded"]["outcome"] == "interrupted"
    assert replayed["same_decisions"] is True
    assert replayed["log_end"] is None


def test_a_sigkilled_episode_log_is_read_by_replay(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = _start_demo(tmp_path, out)
    time.sleep(1.0)  # some chunks reach the disk after the setup record
    os.killpg(proc.pid, signal.SIGKILL)
    assert proc.wait(timeout=60) == -signal.SIGKILL
    assert _group_gone(proc.pid)
    assert not (out / "summary.json").exists()

    log = read_episode(out / "episode.mcap")
    assert log.end is not None and "ends at byte" in log.end
    assert "setup" in log.metadata and not log.summary
    assert len(log.t_s) > 0
    replay = subprocess.run(
        _handover("replay", str(out / "episode.mcap"), "--json"),
        capture_output=True,
        text=True,
        env=_env(),
        timeout=300,
    )
    assert replay.returncode == 0, replay.stderr
    assert "ends at byte" in replay.stderr
    replayed = json.loads(replay.stdout)
    assert replayed["log_end"] == log.end
    # Without a summary, the decisions are checked against the log's own /chart/state.
    assert replayed["states"] and replayed["same_decisions"] is True


def test_the_log_writer_finishes_the_file_when_its_parent_is_killed(tmp_path: Path) -> None:
    """SIGKILL of the episode's process alone: its log writer sees the pipe's end, finishes
    the file (summary, index, footer) with what arrived, and exits."""
    out = tmp_path / "run"
    proc = _start_demo(tmp_path, out)
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait(timeout=60) == -signal.SIGKILL
    assert _group_gone(proc.pid, timeout_s=30.0), "the log writer outlived its parent"
    with (out / "episode.mcap").open("rb") as stream:
        assert make_reader(stream).get_summary() is not None
    log = read_episode(out / "episode.mcap")
    assert log.end is None and "setup" in log.metadata and not log.summary


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_tune_stops_its_workers_and_writes_no_report_on_a_signal(
    tmp_path: Path, signum: signal.Signals, code: int
) -> None:
    out = tmp_path / "tune"
    proc = subprocess.Popen(
        _handover("tune", "--episodes", "40", "--workers", "2", "--out", str(out)),
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=_env(),
        start_new_session=True,
    )
    assert proc.stderr is not None
    first = proc.stderr.readline()
    assert first.startswith("tune: "), first  # the sweep has started its workers
    time.sleep(3.0)
    os.killpg(proc.pid, signum)
    stdout, rest = proc.communicate(timeout=120)
    assert proc.returncode == code
    assert _group_gone(proc.pid), "a worker of the sweep was left running"
    *progress, last = rest.strip().splitlines()
    assert last == f"handover tune: stopped by {signum.name}"
    assert all(line.startswith("tune: ") for line in progress), progress  # its progress only
    assert stdout == ""
    assert not (out / "report.md").exists() and not (out / "controller.toml").exists()


def test_a_signal_after_the_episode_ended_keeps_its_outcome_and_still_ends_the_command(
    tmp_path: Path,
) -> None:
    """A SIGTERM once the chart has reached its own end (the tail, the files being written)
    leaves the outcome the episode had; the command still ends with 143 after the files."""
    from handover.episode import EpisodeOptions, run_episode
    from handover.signals import Interrupted, handled
    from handover.world.scenario import load_scenario

    def signal_when_done(record: object, outputs: object) -> bool:
        if getattr(outputs, "done", False):
            os.kill(os.getpid(), signal.SIGTERM)
        return False

    out = tmp_path / "run"
    options = EpisodeOptions(out_dir=out, progress=False, plot=False, observer=signal_when_done)
    with handled(), pytest.raises(Interrupted) as raised:
        run_episode(load_scenario("cooperative"), options)
    assert raised.value.exit_code == 143
    assert "after the episode ended (released)" in raised.value.message
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "released" and summary["final_state"] == "done"
    assert read_episode(out / "episode.mcap").summary["outcome"] == "released"


def test_a_sigterm_on_the_real_backend_is_the_safe_stop_with_the_object_held(
    ur_emulator: Any, tmp_path: Path
) -> None:
    """``demo --backend ur`` (ur-rtde against the UR controller emulator): a SIGTERM to the
    group takes the chart's safe stop, completes the log and summary, and the gripper is
    never commanded open (the emulator's ground truth)."""
    from handover.emulator.truth_log import episodes

    scenario = tmp_path / "long_grab.toml"
    scenario.write_text(LONG_GRAB)
    emulator = ur_emulator(scenario=str(scenario))
    out = tmp_path / "run"
    argv = ["demo", "--backend", "ur", "--robot-ip", emulator.config.host]
    proc = subprocess.Popen(
        _handover(*argv, "--scenario", str(scenario), "--out", str(out)),
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        env=_env(),
        start_new_session=True,
    )
    assert proc.stderr is not None
    for line in proc.stderr:
        if "-> present" in line:
            break
    os.killpg(proc.pid, signal.SIGTERM)
    rest = proc.stderr.read()
    assert proc.wait(timeout=120) == 143, rest
    assert _group_gone(proc.pid)
    assert rest.strip().splitlines()[-1].startswith("handover demo: stopped by SIGTERM at t = ")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "interrupted" and summary["final_state"] == "stopped"
    assert summary["stop_reason"] == "SIGTERM" and summary["outcome_at_stop"] == "kept"
    assert read_episode(out / "episode.mcap").end is None
    emulator.close()  # the truth log is complete once the emulator stopped
    [truth] = episodes(emulator.config.out_dir / "truth.jsonl")
    commands = [bool(e["closed"]) for e in truth.events if e["event"] == "gripper_command"]
    assert commands == [True]  # closed once to grasp, never opened


def test_a_signal_while_the_commands_load_is_one_line_and_128_plus_n(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import handover.cli as cli

    real = cli.build_parser

    def loading_when_signalled() -> object:
        os.kill(os.getpid(), signal.SIGINT)  # as Ctrl-C while the command modules import
        return real()

    monkeypatch.setattr(cli, "build_parser", loading_when_signalled)
    assert cli.main(["demo"]) == 130
    assert capsys.readouterr().err == "handover: stopped by SIGINT\n"
