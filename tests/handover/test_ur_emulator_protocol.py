"""The UR controller emulator through the real ur-rtde 1.6.5: handshake, data, the mailbox.

Every test talks to its own emulator (a child process on an address of its own, see
``tests/conftest.py``) through ur-rtde's real interfaces, or a raw socket where the test is
about what a broken client sends.
"""

from __future__ import annotations

import socket
import struct
import time
from typing import Any

import numpy as np
import pytest

rtde_receive = pytest.importorskip("rtde_receive")
rtde_control = pytest.importorskip("rtde_control")
rtde_io = pytest.importorskip("rtde_io")
dashboard_client = pytest.importorskip("dashboard_client")


def _wait_for(predicate: Any, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return False


def test_handshake_and_data_packages_carry_the_emulated_arm(ur_emulator: Any) -> None:
    emulator = ur_emulator(scenario="heavy")
    ip = emulator.config.host
    rx = rtde_receive.RTDEReceiveInterface(ip, 500.0)  # every field ur-rtde records
    try:
        snap = emulator.snapshot()
        assert rx.getActualQ() == pytest.approx(snap["q"], abs=1e-9)  # the arm rests at home
        assert rx.getTargetQ() == snap["target_q"]
        assert np.allclose(rx.getFtRawWrench(), snap["ft_raw_wrench"], atol=1.5)  # noise
        assert (rx.getRobotMode(), rx.getSafetyMode(), rx.getRuntimeState()) == (7, 1, 1)
        assert rx.getRobotStatus() == 1 and rx.getSafetyStatusBits() == 1  # power on, normal
        assert rx.getPayload() == pytest.approx(0.9)
        first = rx.getTimestamp()
        assert _wait_for(lambda: rx.getTimestamp() >= first + 0.1)
        pose = rx.getActualTCPPose()
        assert len(pose) == 6 and 0.2 < float(np.linalg.norm(pose[:3])) < 0.85
    finally:
        rx.disconnect()
    dash = dashboard_client.DashboardClient(ip)
    dash.connect()
    try:
        assert dash.polyscopeVersion() == "5.21.0.0"
        assert dash.isInRemoteControl()
        assert dash.getSerialNumber().isdigit()
        assert dash.getLoadedProgram() == "Loaded program: /programs/handover-emulator/heavy.urp"
        assert dash.robotmode() == "Robotmode: RUNNING"
        assert dash.safetystatus() == "Safetystatus: NORMAL"
        dash.send("fly to the moon\n")
        assert dash.receive() == "could not understand: 'fly to the moon'"
    finally:
        dash.disconnect()


def test_servoj_moves_the_arm_and_a_jump_is_a_protective_stop(ur_emulator: Any) -> None:
    emulator = ur_emulator(lockstep=False)
    ip = emulator.config.host
    fields = ["timestamp", "actual_q", "safety_mode", "safety_status_bits"]
    rx = rtde_receive.RTDEReceiveInterface(ip, 500.0, fields)
    ctl = rtde_control.RTDEControlInterface(ip, 500.0)
    try:
        q0 = np.array(rx.getActualQ())
        for i in range(1, 101):  # 0.1 rad on joint 0 in 0.2 s (0.5 rad/s)
            start = ctl.initPeriod()
            assert ctl.servoJ((q0 + [0.001 * i, 0, 0, 0, 0, 0]).tolist(), 0, 0, 0.002, 0.03, 300)
            ctl.waitPeriod(start)
        goal = q0[0] + 0.1
        assert _wait_for(lambda: emulator.snapshot()["target_q"][0] == pytest.approx(goal), 1.0)
        assert _wait_for(lambda: rx.getActualQ()[0] - q0[0] > 0.099, 2.0)  # the servo follows
        assert emulator.snapshot()["safety_mode"] == 1
        jump = q0 + [0.2, 0, 0, 0, 0, 0]  # 0.1 rad in one 2 ms step: 50 rad/s
        ctl.servoJ(jump.tolist(), 0, 0, 0.002, 0.03, 300)
        assert _wait_for(lambda: rx.getSafetyMode() == 3)
        assert rx.isProtectiveStopped()
        snap = emulator.snapshot()
        assert "joint 0" in snap["protective_stop_reason"]
        assert not snap["program_running"]  # the script stopped, as on a real controller
        assert not ctl.servoJ(jump.tolist(), 0, 0, 0.002, 0.03, 300)  # nothing reaches it
        assert abs(rx.getActualQ()[0] - q0[0] - 0.1) < 0.02  # it decelerated and holds
        dash = dashboard_client.DashboardClient(ip)
        dash.connect()
        with pytest.raises(RuntimeError, match="5s after occurrence"):  # too soon to unlock
            dash.unlockProtectiveStop()
        dash.disconnect()
    finally:
        ctl.disconnect()
        rx.disconnect()


def test_zero_ft_sensor_and_set_payload_change_what_the_controller_reports(
    ur_emulator: Any,
) -> None:
    emulator = ur_emulator()
    ip = emulator.config.host
    rx = rtde_receive.RTDEReceiveInterface(
        ip, 500.0, ["timestamp", "actual_TCP_force", "ft_raw_wrench", "payload", "payload_cog"]
    )
    ctl = rtde_control.RTDEControlInterface(ip, 500.0)

    def mean(getter: Any, n: int = 50) -> np.ndarray:
        samples = []
        for _ in range(n):
            samples.append(getter())
            time.sleep(0.002)
        return np.mean(samples, axis=0)

    try:
        assert np.linalg.norm(mean(rx.getActualTCPForce)[:3]) > 1.0  # the sensor's bias
        raw_before = mean(rx.getFtRawWrench)
        assert ctl.zeroFtSensor()
        assert emulator.snapshot()["ft_zero"] != [0.0] * 6
        zeroed = mean(rx.getActualTCPForce)
        assert np.linalg.norm(zeroed[:3]) < 0.3  # zero at rest, within the noise
        assert ctl.setPayload(1.4, [0.0, 0.0, 0.05])
        assert rx.getPayload() == pytest.approx(1.4)
        assert rx.getPayloadCog() == pytest.approx([0.0, 0.0, 0.05])
        snap = emulator.snapshot()
        assert snap["payload_kg"] == pytest.approx(1.4)
        # The controller now expects 0.5 kg more than the gripper weighs: what the flange holds
        # beyond the payload's weight is that much short (base z); the raw reading is as it was.
        shifted = mean(rx.getActualTCPForce)
        assert shifted[2] - zeroed[2] == pytest.approx(-0.5 * 9.81, abs=0.3)
        assert np.allclose(mean(rx.getFtRawWrench)[:3], raw_before[:3], atol=0.3)
    finally:
        ctl.stopScript()
        ctl.disconnect()
        rx.disconnect()


def test_an_unknown_mailbox_command_is_reported_and_stops_the_script(ur_emulator: Any) -> None:
    emulator = ur_emulator()
    ip = emulator.config.host
    ctl = rtde_control.RTDEControlInterface(ip, 500.0)
    io = rtde_io.RTDEIOInterface(ip)
    try:
        assert io.setToolDigitalOut(0, True)  # pin 0 drives the gripper, on its own recipe
        assert _wait_for(lambda: emulator.snapshot()["tool_do"] == 1)
        assert _wait_for(lambda: emulator.snapshot()["gripper"] in ("closing", "closed"))
        assert ctl.isProgramRunning()
        assert not ctl.teachMode()  # a command the emulator does not execute
        snap = emulator.snapshot()
        assert snap["errors"] == [
            "mailbox command teachMode (id 18) is not emulated: the control script stopped"
        ]
        assert not ctl.isProgramRunning()
    finally:
        io.disconnect()
        ctl.disconnect()


def _packet(command: str, payload: bytes = b"") -> bytes:
    return struct.pack(">HB", 3 + len(payload), ord(command)) + payload


def _read(sock: socket.socket) -> tuple[int, bytes]:
    header = b""
    while len(header) < 3:
        chunk = sock.recv(3 - len(header))
        if not chunk:
            raise ConnectionError("closed")
        header += chunk
    size, command = struct.unpack(">HB", header)
    body = b""
    while len(body) < size - 3:
        body += sock.recv(size - 3 - len(body))
    return command, body


def _text(body: bytes) -> str:
    return body[1 : 1 + body[0]].decode()


def test_a_malformed_rtde_packet_gets_a_protocol_error_and_the_emulator_serves_on(
    ur_emulator: Any,
) -> None:
    emulator = ur_emulator()
    ip = emulator.config.host
    with socket.create_connection((ip, 30004), timeout=5.0) as sock:
        sock.sendall(_packet("V", struct.pack(">H", 2)))
        assert _read(sock) == (ord("V"), b"\x01")
        sock.sendall(_packet("X"))  # no such command
        command, body = _read(sock)
        assert command == ord("M") and "unknown RTDE command 88" in _text(body)
        sock.sendall(_packet("U", b"\x07" + b"\x00" * 4))  # a recipe never set up
        command, body = _read(sock)
        assert command == ord("M") and "input recipe 7" in _text(body)
        sock.sendall(_packet("I", b"input_int_register_3,warp_drive"))
        command, body = _read(sock)  # the real answer to a name it does not know
        assert command == ord("I") and body == b"\x00INT32,NOT_FOUND"
        sock.sendall(b"\x00\x01U")  # a size below the header: the stream is lost
        command, body = _read(sock)
        assert command == ord("M") and "closing the connection" in _text(body)
        with pytest.raises((ConnectionError, OSError)):
            _read(sock)
    rx = rtde_receive.RTDEReceiveInterface(ip, 500.0, ["timestamp", "actual_q"])
    try:  # another client is served as before
        assert rx.getActualQ() == pytest.approx(emulator.snapshot()["q"], abs=1e-9)
    finally:
        rx.disconnect()
    assert len(emulator.snapshot()["errors"]) == 3


def test_an_input_register_another_client_writes_is_answered_in_use(
    ur_emulator: Any,
) -> None:
    emulator = ur_emulator()
    ip = emulator.config.host
    ctl = rtde_control.RTDEControlInterface(ip, 500.0)  # writes input_int_register_0 ...
    try:
        with socket.create_connection((ip, 30004), timeout=5.0) as sock:
            sock.sendall(_packet("I", b"input_int_register_0,input_int_register_40"))
            assert _read(sock) == (ord("I"), b"\x00IN_USE,INT32")
    finally:
        ctl.disconnect()
