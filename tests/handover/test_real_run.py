"""``demo --backend ur``: the errors a user sees before anything moves, through the real
ur-rtde (the episodes themselves are in ``test_ur_emulator_episode.py``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from handover.cli import main

pytest.importorskip("dashboard_client", reason="ur-rtde (the real extra) is not installed")


def test_an_unreachable_robot_is_one_line_and_exit_2(
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    free_loopback_address: str,
) -> None:
    monkeypatch.chdir(tmp_path)  # the default output folder is runs/ under the cwd
    ip = free_loopback_address  # nothing listens there: every port refuses
    assert main(["demo", "--backend", "ur", "--robot-ip", ip]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"cannot reach the UR5e at {ip}" in err[0]
    assert not (tmp_path / "runs").exists()  # nothing written before the robot answers


def test_a_robot_that_is_not_running_is_refused_before_anything_moves(
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    ur_emulator: Any,
) -> None:
    monkeypatch.chdir(tmp_path)
    emulator = ur_emulator(powered=False)
    assert main(["demo", "--backend", "ur", "--robot-ip", emulator.config.host]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "robot mode POWER_OFF" in err[0] and "power the arm on" in err[0]
    assert not emulator.snapshot()["program_running"]  # no control script was uploaded
    assert not (tmp_path / "runs").exists()
