"""``handover check-robot`` through the real ur-rtde against the UR controller emulator."""

from __future__ import annotations

import json
from typing import Any

import pytest

from handover.cli import main

pytest.importorskip("rtde_receive", reason="ur-rtde (the real extra) is not installed")


def test_check_robot_json_reports_a_ready_robot_and_finds_what_is_wrong(
    ur_emulator: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    ready = ur_emulator(scenario="tapper")
    argv = ["check-robot", "--robot-ip", ready.config.host, "--json", "--seconds", "0.5"]
    code = main(argv)
    report = json.loads(capsys.readouterr().out)
    # The rate is this machine's to give (a loaded one pauses the emulator): nothing else.
    assert all(p.startswith("RTDE delivered") for p in report["problems"])
    assert code == (1 if report["problems"] else 0)
    assert report["controller_version"] == "5.21.0.0" and report["polyscope_version"] == "5.21.0.0"
    assert (report["robot_mode"], report["safety_mode"]) == ("RUNNING", "NORMAL")
    assert report["remote_control"] is True and report["emulator_scenario"] == "tapper"
    assert report["payload_kg"] == pytest.approx(report["expected_payload_kg"])
    wrench = report["wrench_at_rest"]
    assert wrench["samples"] > 50 and 0.05 < max(wrench["std"][:3]) < 0.5  # the sensor's noise
    assert report["rtde_rate_hz"] > 0.0 and report["rtde_requested_hz"] == 500.0
    assert not ready.snapshot()["program_running"]  # nothing uploaded, nothing moved

    off = ur_emulator(powered=False, remote_control=False)
    code = main(["check-robot", "--robot-ip", off.config.host, "--json", "--seconds", "0.3"])
    problems = json.loads(capsys.readouterr().out)["problems"]
    assert code == 1
    assert any(p.startswith("robot mode POWER_OFF: power the arm on") for p in problems)
    assert any("local control" in p for p in problems)


def test_check_robot_without_a_robot_is_a_connection_error(
    free_loopback_address: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["check-robot", "--robot-ip", free_loopback_address]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"cannot check the UR5e at {free_loopback_address}" in err[0]
