"""The emulated controller's dashboard server (port 29999): one text line in, one out.

The replies are the PolyScope 5 dashboard server's, as ur-rtde's ``DashboardClient`` reads
them: it greets with ``Connected: Universal Robots Dashboard Server``; ``PolyscopeVersion``,
``get serial number``, ``get robot model``, ``robotmode``, ``safetymode``, ``safetystatus``,
``programState``, ``running``, ``is in remote control``, ``get loaded program``; and the
commands ``power on``, ``power off``, ``brake release``, ``play``, ``stop``, ``pause``,
``unlock protective stop``, ``close safety popup``, ``close popup``, ``popup``,
``addToLog``, ``isProgramSaved``, ``restart safety``, ``quit`` and ``load``.

The scenario: the emulator's loaded program is ``/programs/handover-emulator/<scenario>.urp``
(:func:`robot.ur_preflight.emulator_program`), which ``get loaded program`` reports and
``handover demo --backend ur`` checks against its own ``--scenario``. ``load`` with such a
path (a shipped scenario's name) resets the simulated world to that scenario, only while
no program runs.
"""

from __future__ import annotations

import socket
from collections.abc import Callable

from handover.emulator.controller import (
    PAUSED,
    PLAYING,
    PROTECTIVE_STOP,
    ROBOT_MODE_NAMES,
    RUNNING,
    SAFETY_MODE_NAMES,
    EmulatedController,
)
from handover.emulator.tcp_service import Session, TcpService
from robot.ur_preflight import emulator_program

DASHBOARD_PORT = 29999
GREETING = "Connected: Universal Robots Dashboard Server"


class DashboardSession(Session):
    """One dashboard client."""

    def __init__(
        self,
        sock: socket.socket,
        peer: str,
        service: TcpService,
        controller: EmulatedController,
        load: Callable[[str], str | None],
    ) -> None:
        super().__init__(sock, peer, service)
        self.controller = controller
        self._load = load

    def serve(self) -> None:
        self.controller.report("client_connected", interface="dashboard", peer=self.peer)
        try:
            if not self.send(f"{GREETING}\n".encode()):
                return
            buffer = b""
            while True:
                data = self.recv(4096)
                if not data:
                    return
                buffer += data
                while b"\n" in buffer:
                    line, buffer = buffer.split(b"\n", 1)
                    text = line.decode("utf-8", errors="replace").strip()
                    if not text:
                        continue
                    reply = self.answer(text)
                    if not self.send(f"{reply}\n".encode()):
                        return
                    if text == "quit":
                        return
        finally:
            self.controller.report("client_disconnected", interface="dashboard", peer=self.peer)

    def answer(self, line: str) -> str:
        """The dashboard server's one-line reply to ``line``."""
        c = self.controller
        cmd = line.strip()
        lower = cmd.lower()
        with c.lock:
            program = emulator_program(c.scenario.name)
            if lower == "polyscopeversion" or lower == "version":
                return f"URSoftware {c.identity.polyscope_version} (emulated)"
            if lower == "get serial number":
                return c.identity.serial_number
            if lower == "get robot model":
                return c.identity.robot_model
            if lower == "robotmode":
                return f"Robotmode: {ROBOT_MODE_NAMES.get(c.robot_mode, 'UNKNOWN')}"
            if lower == "safetymode":
                return f"Safetymode: {SAFETY_MODE_NAMES.get(c.safety_mode, 'UNKNOWN')}"
            if lower == "safetystatus":
                return f"Safetystatus: {SAFETY_MODE_NAMES.get(c.safety_mode, 'UNKNOWN')}"
            if lower == "programstate":
                state = {PLAYING: "PLAYING", PAUSED: "PAUSED"}.get(c.runtime_state, "STOPPED")
                return f"{state} {program.rsplit('/', 1)[-1]}"
            if lower == "running":
                return f"Program running: {'true' if c.runtime_state == PLAYING else 'false'}"
            if lower == "is in remote control":
                return "true" if c.remote_control else "false"
            if lower == "get loaded program":
                return f"Loaded program: {program}"
            if lower == "isprogramsaved":
                return f"true {program.rsplit('/', 1)[-1]}"
            if lower == "power on":
                c.power_on()
                return "Powering on"
            if lower == "power off":
                c.power_off()
                return "Powering off"
            if lower == "brake release":
                c.brake_release()
                return "Brake releasing"
            if lower == "play":
                if c.robot_mode != RUNNING or c.safety_mode == PROTECTIVE_STOP:
                    return "Failed to execute: play"
                if c.program is None:
                    c.playing_loaded = True
                c.paused = False
                return "Starting program"
            if lower == "stop":
                return "Stopped" if c.stop_program() else "Failed to execute: stop"
            if lower == "pause":
                if c.runtime_state != PLAYING:
                    return "Failed to execute: pause"
                c.paused = True
                if c.motion.mode != "hold":
                    c.motion.stop(4.0)
                return "Pausing program"
            if lower == "unlock protective stop":
                return c.unlock_protective_stop()
            if lower == "close safety popup":
                return "closing safety popup"
            if lower == "close popup":
                return "closing popup"
            if lower.startswith("popup"):
                return "showing popup"
            if lower.startswith("addtolog"):
                c.report("dashboard_log", message=cmd[len("addToLog") :].strip())
                return "Added log message"
            if lower == "restart safety":
                c.stop_program("restart safety")
                c.safety_mode = 1
                c.power_off()
                return "Restarting safety"
            if lower == "quit":
                return "Disconnected"
            if lower == "shutdown":
                c.power_off()
                return "Shutting down"
        if lower.startswith("load "):
            path = cmd[5:].strip()
            problem = self._load(path)
            return f"Loading program: {path}" if problem is None else problem
        return f"could not understand: '{cmd}'"


class DashboardServer:
    """The dashboard port of one emulated controller."""

    def __init__(
        self,
        controller: EmulatedController,
        host: str,
        load: Callable[[str], str | None],
        port: int = DASHBOARD_PORT,
    ) -> None:
        self.service = TcpService(
            "dashboard",
            host,
            port,
            lambda sock, peer, svc: DashboardSession(sock, peer, svc, controller, load),
        )

    def stop(self) -> None:
        self.service.stop()
