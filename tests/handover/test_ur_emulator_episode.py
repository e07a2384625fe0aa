"""``handover demo --backend ur`` end to end: ur-rtde 1.6.5 against the UR controller emulator.

The handover controller drives the emulated UR5e through ur-rtde's real receive and control
interfaces (its control script and register mailbox) and the Robotiq URCap socket; the
emulator's ground-truth log says what happened to the object. A protective stop and a lost
connection mid-episode end it without the gripper ever being commanded open.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from handover.cli import main
from handover.emulator.controller import Injection
from handover.emulator.truth_log import episodes

pytest.importorskip("rtde_control", reason="ur-rtde (the real extra) is not installed")


@pytest.fixture
def ur_toml(tmp_path: Path, realtime_ok: bool) -> Path:
    """A ``[ur]`` table giving the control loop real-time priority where the system allows."""
    path = tmp_path / "ur.toml"
    path.write_text(f"[ur]\nrealtime_priority = {10 if realtime_ok else 0}\n")
    return path


def _demo(emulator: Any, scenario: str, out: Path, ur_toml: Path) -> tuple[int, dict[str, Any]]:
    argv = ["demo", "--backend", "ur", "--robot-ip", emulator.config.host, "--json"]
    argv += ["--scenario", scenario, "--out", str(out), "--ur-config", str(ur_toml)]
    code = main(argv)
    return code, json.loads((out / "summary.json").read_text())


def _gripper_commands(emulator: Any) -> list[bool]:
    emulator.close()  # the truth log is complete once the emulator stopped
    [episode] = episodes(emulator.config.out_dir / "truth.jsonl")
    return [bool(e["closed"]) for e in episode.events if e["event"] == "gripper_command"]


def test_the_cooperative_handover_is_released_through_ur_rtde(
    ur_emulator: Any,
    tmp_path: Path,
    ur_toml: Path,
    realtime_ok: bool,
    capsys: pytest.CaptureFixture[str],
) -> None:
    emulator = ur_emulator(scenario="cooperative", realtime_priority=20 if realtime_ok else 0)
    code, summary = _demo(emulator, "cooperative", tmp_path / "run", ur_toml)
    assert code == 0
    assert summary["outcome"] == "released" and summary["emulator_scenario"] == "cooperative"
    assert json.loads(capsys.readouterr().out)["outcome"] == "released"
    emulator.close()
    [truth] = episodes(emulator.config.out_dir / "truth.jsonl")
    assert truth.outcome == "released"  # the person held the object when the fingers opened
    assert truth.release_latency_s is not None and 0.05 < truth.release_latency_s < 0.5


def test_a_protective_stop_mid_episode_is_the_safe_stop_with_the_gripper_closed(
    ur_emulator: Any, tmp_path: Path, ur_toml: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    stop = Injection("protective_stop", "grasp", 0.3)  # carrying the object
    emulator = ur_emulator(scenario="cooperative", injections=(stop,))
    wrong = ["demo", "--backend", "ur", "--robot-ip", emulator.config.host, "--scenario", "heavy"]
    assert main(wrong) == 2  # before anything is uploaded
    assert "runs scenario 'cooperative', this run asks for 'heavy'" in capsys.readouterr().err
    code, summary = _demo(emulator, "cooperative", tmp_path / "run", ur_toml)
    assert code == 1
    assert summary["outcome"] == "kept" and summary["final_state"] == "stopped"  # the safe stop
    assert summary["robot_stop"]["kind"] == "protective_stop"
    assert "protective stop" in summary["stop_reason"]
    assert emulator.snapshot()["object_attached"]  # still in the fingers
    assert _gripper_commands(emulator) == [True]  # closed once to grasp, never opened


def test_a_lost_connection_mid_episode_is_a_fault_with_the_gripper_closed(
    ur_emulator: Any, tmp_path: Path, ur_toml: Path
) -> None:
    cut = Injection("network_loss", "grasp", 0.3)
    emulator = ur_emulator(scenario="cooperative", injections=(cut,))
    code, summary = _demo(emulator, "cooperative", tmp_path / "run", ur_toml)
    assert code == 1
    assert summary["outcome"] == "fault" and "robot_stop" not in summary
    reason = summary["fault_reason"]
    assert reason.startswith("backend: ") and emulator.config.host in reason
    assert "lost the RTDE connection" in reason or "no new RTDE data" in reason
    assert _gripper_commands(emulator) == [True]
