"""``handover view`` and ``handover demo --view`` as a user runs them."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from handover.cli import main
from handover.episode import EpisodeOptions, run_episode
from handover.world.scenario import load_scenario

pytest.importorskip("viser", reason="the viewer needs the 'view' extra (pip install viser)")


def test_view_of_a_missing_log_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["view", str(tmp_path / "missing.mcap"), "--port", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no such episode log" in err[0]


def test_view_without_a_log_and_no_runs_is_exit_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["view"]) == 2
    assert "no LOG.mcap given" in capsys.readouterr().err


def test_a_bad_port_or_host_is_exit_2(tmp_path: Path) -> None:
    assert main(["view", str(tmp_path / "x.mcap"), "--port", "70000"]) == 2
    assert main(["demo", "--view", "--view-port", "-1"]) == 2
    # An address of no interface here (viser would try port after port on it, forever).
    assert main(["view", str(tmp_path / "x.mcap"), "--host", "192.0.2.1"]) == 2
    assert main(["view", str(tmp_path / "x.mcap"), "--host", "999.1.1.1"]) == 2


def _wait_for(path: Path, pattern: re.Pattern[str], process: subprocess.Popen[Any]) -> str:
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline:
        match = pattern.search(path.read_text())
        if match:
            return match.group(1)
        assert process.poll() is None, path.read_text()
        time.sleep(0.1)
    raise AssertionError(f"not seen in {path.name}: {pattern.pattern}")


def _page(url: str) -> str:
    with urllib.request.urlopen(url, timeout=30.0) as response:
        assert response.status == 200
        return response.read().decode(errors="replace")


def test_demo_view_serves_the_episode_live_then_its_log_until_ctrl_c(tmp_path: Path) -> None:
    stdout, stderr = tmp_path / "stdout.json", tmp_path / "stderr.txt"
    command = [sys.executable, "-m", "handover", "demo", "--view", "--view-port", "0"]
    command += ["--json", "--out", str(tmp_path / "run")]
    with stdout.open("w") as out, stderr.open("w") as err:
        process = subprocess.Popen(command, stdout=out, stderr=err, stdin=subprocess.DEVNULL)
    try:
        url = _wait_for(stderr, re.compile(r"viewer: (http://\S+)"), process)
        assert "<html" in _page(url).lower()
        _wait_for(stderr, re.compile(r"(playing the episode back)"), process)
        summary = json.loads(stdout.read_text())  # exactly one JSON object on stdout
        assert "<html" in _page(url).lower()  # still serving: the log's playback
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=60.0) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    with pytest.raises(OSError):  # the viewer process ended with the demo
        _page(url)
    plain = run_episode(load_scenario("cooperative"), EpisodeOptions(write=False, progress=False))
    for key in ("outcome", "states", "events", "release_latency_s", "t_released"):
        assert summary[key] == plain[key], key
    assert os.path.exists(tmp_path / "run" / "episode.mcap")
