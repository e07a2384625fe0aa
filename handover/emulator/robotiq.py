"""The Robotiq gripper URCap's socket (port 63352), driving the simulated gripper.

The URCap's ASCII protocol as ur-rtde's ``RobotiqGripper`` and
:class:`robot.ur_gripper.RobotiqSocketGripper` speak it: ``SET VAR v [VAR v ...]`` answered
``ack``, ``GET VAR`` answered ``VAR n`` (several GETs in one packet, one line each). Variables:
ACT (activate), STA (0 reset, 1 activating, 3 active), GTO (go to), POS (requested on SET,
actual on GET; 0 open, 255 closed), PRE (the requested position), OBJ (0 moving, 1/2
stopped on something while opening/closing, 3 at the requested position), SPE, FOR, ATR,
FLT (0: no fault).

A position request above 127 closes the simulated gripper, one below opens it; the fingers
then take the simulated gripper's actuation delay. Closing on the object stops at POS 75
(the 2F-85's 85 mm stroke on a 6 cm object) with OBJ 2. Activation takes
:data:`ACTIVATION_S` of world time and does not stroke the fingers.
"""

from __future__ import annotations

import socket

from handover.emulator.controller import EmulatedController
from handover.emulator.tcp_service import Session, TcpService
from robot.backend import GripperState

ROBOTIQ_PORT = 63352
#: Activation time [s] (world time).
ACTIVATION_S = 0.3
#: Where the fingers stop on the object [Robotiq units].
POSITION_ON_OBJECT = 75


class RobotiqGripperState:
    """The URCap's registers; the fingers themselves are the simulated gripper."""

    def __init__(self, controller: EmulatedController) -> None:
        self.controller = controller
        self.values: dict[str, int] = {
            "ACT": 0,
            "STA": 0,
            "GTO": 0,
            "PRE": 0,
            "SPE": 255,
            "FOR": 150,
            "ATR": 0,
            "ADR": 0,
            "MOD": 0,
            "FLT": 0,
        }
        self._active_at_s: float | None = None

    def world_loaded(self) -> None:
        """A new world's gripper is open: so is the requested position (activation stays)."""
        with self.controller.lock:
            self.values.update(PRE=0, GTO=0)

    def set(self, values: dict[str, int]) -> bool:
        """Apply one SET line; False if a variable is unknown."""
        if any(name not in self.values and name != "POS" for name in values):
            return False
        c = self.controller
        with c.lock:
            if "ACT" in values:
                if values["ACT"] == 0:
                    self.values.update(ACT=0, STA=0, GTO=0)
                    self._active_at_s = None
                elif self.values["ACT"] == 0:
                    self.values.update(ACT=1, STA=1)
                    self._active_at_s = c.world.t_s + ACTIVATION_S
            for name, value in values.items():
                if name not in ("ACT", "POS"):
                    self.values[name] = int(value)
            if "POS" in values:
                self.values["PRE"] = max(0, min(255, int(values["POS"])))
            moved = "POS" in values or "GTO" in values
            if moved and self._status() == 3 and self.values["GTO"] == 1:
                c.world.command_gripper(self.values["PRE"] > 127)
        return True

    def _status(self) -> int:
        if self.values["STA"] == 1 and self._active_at_s is not None:
            if self.controller.world.t_s >= self._active_at_s:
                self.values["STA"] = 3
        return self.values["STA"]

    def get(self, name: str) -> int | None:
        c = self.controller
        with c.lock:
            if name == "STA":
                return self._status()
            if name in ("POS", "OBJ"):
                state = c.world.state()
                on_object = c.world.object_between_fingers and self.values["PRE"] > 127
                stop = POSITION_ON_OBJECT if on_object else self.values["PRE"]
                if name == "POS":
                    return int(round((1.0 - state.gripper_opening) * stop))
                if state.gripper in (GripperState.CLOSING, GripperState.OPENING):
                    return 0
                return 2 if state.gripper is GripperState.CLOSED and on_object else 3
            return self.values.get(name)


class RobotiqSession(Session):
    """One client of the URCap socket."""

    def __init__(
        self, sock: socket.socket, peer: str, service: TcpService, gripper: RobotiqGripperState
    ) -> None:
        super().__init__(sock, peer, service)
        self.gripper = gripper

    def serve(self) -> None:
        c = self.gripper.controller
        c.report("client_connected", interface="robotiq", peer=self.peer)
        partial = ""
        try:
            while True:
                data = self.recv(4096)
                if not data:
                    return
                text = partial + data.decode("ascii", errors="replace")
                *lines, partial = text.split("\n")
                replies = [self.answer(line.strip()) for line in lines if line.strip()]
                if replies and not self.send("".join(replies).encode("ascii")):
                    return
        finally:
            c.report("client_disconnected", interface="robotiq", peer=self.peer)

    def answer(self, line: str) -> str:
        """``ack`` for a good SET, ``VAR n`` (newline-terminated) for a GET, else ``?``."""
        words = line.split()
        if words[:1] == ["SET"] and len(words) >= 3 and len(words) % 2 == 1:
            try:
                values = {words[i]: int(words[i + 1]) for i in range(1, len(words), 2)}
            except ValueError:
                return "?"
            return "ack" if self.gripper.set(values) else "?"
        if words[:1] == ["GET"] and len(words) == 2:
            value = self.gripper.get(words[1])
            return f"{words[1]} {'?' if value is None else value}\n"
        return "?"


class RobotiqServer:
    """The URCap socket of one emulated controller."""

    def __init__(self, controller: EmulatedController, host: str, port: int = ROBOTIQ_PORT):
        self.gripper = RobotiqGripperState(controller)
        self.service = TcpService(
            "robotiq",
            host,
            port,
            lambda sock, peer, svc: RobotiqSession(sock, peer, svc, self.gripper),
        )

    def stop(self) -> None:
        self.service.stop()
