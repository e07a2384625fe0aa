"""The real-arm backend: its configuration checks (also through TOML loading), the
missing-extra error (where ur-rtde is not installed), and the backend itself through the real
ur-rtde 1.6.5 against the project's UR controller emulator (see ``tests/conftest.py``)."""

from __future__ import annotations

import importlib.util
from typing import Any

import numpy as np
import pytest

from handover.config import from_mapping
from handover.errors import USER_ERRORS, ConfigError
from robot.backend import GripperState
from robot.errors import BackendError, MissingExtraError, ParameterError, RobotUserError
from robot.ur_gripper import ToolOutputParams
from robot.ur_rtde import INSTALL_HINT, UrRtdeBackend, UrRtdeConfig, check_robot_address

UR_RTDE_INSTALLED = importlib.util.find_spec("rtde_control") is not None


@pytest.mark.skipif(UR_RTDE_INSTALLED, reason="ur-rtde is installed: the missing path cannot run")
def test_missing_extra_names_the_install_command() -> None:
    with pytest.raises(MissingExtraError) as info:
        UrRtdeBackend(UrRtdeConfig(robot_ip="192.168.1.10"))
    message = str(info.value)
    assert INSTALL_HINT in message and "ur-rtde" in message
    assert isinstance(info.value, RobotUserError)  # the CLI prints one line and exits 2
    assert isinstance(info.value, USER_ERRORS)
    assert isinstance(info.value, ImportError)


def test_the_backend_refuses_a_config_of_the_wrong_type() -> None:
    with pytest.raises(ParameterError, match="config"):
        UrRtdeBackend({"robot_ip": "192.168.1.10"})  # type: ignore[arg-type]


@pytest.mark.parametrize("address", ["192.168.1.10", "10.0.0.2", "::1", "ur5e.local", "ursim"])
def test_good_robot_addresses(address: str) -> None:
    assert check_robot_address(address) == address


@pytest.mark.parametrize("address", ["", "192.168.1", "999.1.1.1", "robot ip", "-ur", 42, None])
def test_bad_robot_addresses(address: object) -> None:
    with pytest.raises(ParameterError, match="robot_ip"):
        UrRtdeConfig(robot_ip=address)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("frequency_hz", 600.0),
        ("frequency_hz", 0.0),
        ("lookahead_time_s", 0.01),
        ("lookahead_time_s", 0.5),
        ("servo_gain", 50.0),
        ("servo_gain", 3000.0),
        ("max_step_rad", 1.0),
        ("max_step_rad", float("nan")),
        ("gripper", "magnet"),
        ("pacing", "sometimes"),
        ("realtime_priority", 100),
        ("fresh_wait_s", 0.01),
    ],
)
def test_out_of_range_settings_are_refused(field: str, value: object) -> None:
    with pytest.raises(ParameterError, match=field):
        UrRtdeConfig(robot_ip="192.168.1.10", **{field: value})  # type: ignore[arg-type]


def test_defaults_are_the_documented_servo_settings() -> None:
    config = UrRtdeConfig(robot_ip="192.168.1.10")
    assert config.period_s == pytest.approx(0.002)
    assert config.lookahead_time_s == 0.03 and config.servo_gain == 300.0
    assert config.gripper == "robotiq" and config.robotiq.port == 63352
    assert config.pacing == "stream" and config.realtime_priority == 0


def test_config_loads_from_toml_tables_with_nested_gripper_settings() -> None:
    data = {
        "robot_ip": "192.168.1.10",
        "gripper": "tool_output",
        "tool_output": {"pin": 1, "closed_level": False, "actuation_s": 0.3},
        "robotiq": {"speed": 60},
    }
    config = from_mapping(UrRtdeConfig, data, source="ur.toml", prefix="ur")
    assert config.tool_output.pin == 1 and config.robotiq.speed == 60
    with pytest.raises(ConfigError, match=r"ur\.robotiq\.speed"):
        from_mapping(
            UrRtdeConfig, {**data, "robotiq": {"speed": 999}}, source="ur.toml", prefix="ur"
        )
    with pytest.raises(ConfigError, match="missing required field"):
        from_mapping(UrRtdeConfig, {"gripper": "none"}, source="ur.toml", prefix="ur")


# --- the backend through ur-rtde against the emulator ---------------------------------

rtde_control = pytest.importorskip("rtde_control")


def _until(predicate: Any, arm: UrRtdeBackend, cycles: int = 1000) -> bool:
    """Run cycles (read, hold the joints, sync) until ``predicate()``; False if it never was."""
    for _ in range(cycles):
        state = arm.read()
        arm.command_joints(state.q_rad if arm._last_target is None else arm._last_target)
        arm.sync()
        if predicate():
            return True
    return False


def test_the_backend_reads_servos_and_closes_the_robotiq_gripper(ur_emulator: Any) -> None:
    emulator = ur_emulator()
    config = UrRtdeConfig(robot_ip=emulator.config.host)  # Robotiq over the URCap socket
    with UrRtdeBackend(config) as arm:
        state = arm.read()
        assert 0.0 <= state.t_s < 0.1
        assert state.q_rad.tolist() == pytest.approx(emulator.snapshot()["q"], abs=1e-9)
        assert state.gripper is GripperState.OPEN
        times = []
        for i in range(1, 51):  # 0.05 rad on joint 5 in 0.1 s: one fresh package a cycle
            arm.command_joints(state.q_rad + np.r_[0, 0, 0, 0, 0, 0.001 * i])
            arm.sync()
            times.append(arm.read().t_s)
        # The controller's clock, never a repeated package; once the emulator's lockstep has
        # taken over (a tick or two after the first servo command), one 2 ms tick a command
        # (on a loaded machine now and then two: a package the client's read came too late for).
        assert min(np.diff(times)) > 0.0019
        one_tick = np.isclose(np.diff(times[-40:]), 0.002)
        assert one_tick.sum() >= 36, np.diff(times[-40:])
        # The last target reaches the arm (within a tick or two of the emulator's relay).
        goal = state.q_rad[5] + 0.05
        assert _until(lambda: abs(emulator.snapshot()["target_q"][5] - goal) < 1e-6, arm, 50)
        with pytest.raises(BackendError, match="refusing a servo target"):
            arm.command_joints(state.q_rad + 0.5)  # a jump never reaches the arm
        arm.set_gripper(True)
        assert _until(lambda: arm.read().gripper is GripperState.CLOSED, arm)
        snap = emulator.snapshot()
        assert snap["gripper_closed_cmd"] and snap["object_attached"]
        arm.set_payload(1.4, np.array([0.0, 0.0, 0.06]))
        arm.zero_ft_sensor()
        snap = emulator.snapshot()
        assert snap["payload_kg"] == pytest.approx(1.4) and any(snap["ft_zero"])
        with pytest.raises(ParameterError, match="mass_kg"):
            arm.set_payload(9.0, np.zeros(3))
    assert not emulator.snapshot()["program_running"]  # servoStop and stopScript on close
    assert emulator.snapshot()["gripper_closed_cmd"]  # close never opens the gripper
    arm.close()  # twice is fine
    with pytest.raises(BackendError, match="closed"):
        arm.read()


def test_a_controller_stop_is_robot_stopped_and_a_cut_link_a_backend_error(
    ur_emulator: Any,
) -> None:
    from robot.errors import RobotStopped

    emulator = ur_emulator()
    with UrRtdeBackend(UrRtdeConfig(robot_ip=emulator.config.host, gripper="none")) as arm:
        arm.read()
        emulator.call("protective_stop", "a collision (test)")
        with pytest.raises(RobotStopped, match="protective stop") as info:
            _until(lambda: False, arm, cycles=200)
        assert info.value.kind == "protective_stop"
    cut = ur_emulator()
    with UrRtdeBackend(UrRtdeConfig(robot_ip=cut.config.host, gripper="none")) as arm:
        arm.read()
        cut.call("network_loss")
        # Whichever side notices first: the receive stream, or the control link under servoJ.
        lost = "lost the RTDE connection|no new RTDE data|servoJ to the UR5e at .* failed"
        with pytest.raises(BackendError, match=lost):
            _until(lambda: False, arm, cycles=500)


def test_a_powered_off_robot_is_refused_before_anything_is_uploaded(ur_emulator: Any) -> None:
    emulator = ur_emulator(powered=False)
    with pytest.raises(BackendError, match="robot mode POWER_OFF.*power the arm on"):
        UrRtdeBackend(UrRtdeConfig(robot_ip=emulator.config.host, gripper="none"))
    assert not emulator.snapshot()["program_running"]


def test_the_tool_output_gripper_drives_the_emulated_gripper(ur_emulator: Any) -> None:
    emulator = ur_emulator()
    config = UrRtdeConfig(
        robot_ip=emulator.config.host,
        gripper="tool_output",
        tool_output=ToolOutputParams(actuation_s=0.1),
    )
    with UrRtdeBackend(config) as arm:
        arm.read()
        arm.set_gripper(True)
        assert _until(lambda: emulator.snapshot()["tool_do"] == 1, arm, cycles=200)
        assert _until(lambda: emulator.snapshot()["gripper"] == "closed", arm)
        assert arm.read().gripper is GripperState.CLOSED
