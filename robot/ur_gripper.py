"""Grippers of the real UR5e: a Robotiq 2F over its URCap socket, or the tool digital outputs.

Not tested against a robot or a gripper (see :mod:`robot.ur_rtde`): the Robotiq protocol is
tested against a local server that speaks it and against the UR controller emulator's URCap
socket, the tool output through ur-rtde's ``RTDEIOInterface`` against the emulator.

:class:`RobotiqSocketGripper` speaks the Robotiq URCap's ASCII protocol on port 63352, the
way ur-rtde's ``robotiq_gripper`` example does: ``SET ACT 1``, ``SET POS n SPE s FOR f GTO 1``
answered by ``ack``; ``GET OBJ`` / ``GET POS`` / ``GET PRE`` answered by ``OBJ 3`` etc. (POS 0
is open, 255 closed; OBJ 0 moving, 1/2 stopped on an object while opening/closing, 3 at the
requested position; PRE echoes the requested position). Like that example, it takes each
answer to arrive in one piece (one ``recv``). Activation and the first reading
block, before the control loop starts; inside the loop nothing blocks: :meth:`poll` keeps at
most one request in flight and reads its answer without waiting, so a 2 ms cycle never waits
on the gripper's round trip. A request left unanswered for ``timeout_s`` raises
:class:`~robot.errors.BackendError` (the loop then faults and holds; the gripper is not opened).

:class:`ToolOutputGripper` drives a gripper wired to a tool digital output through
``RTDEIOInterface.setToolDigitalOut``; with no feedback, its state is the command's age
against an assumed actuation time.
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from robot.backend import GripperState
from robot.errors import BackendError, ParameterError

#: The Robotiq URCap's socket on the robot controller.
ROBOTIQ_PORT = 63352

_ACTIVATED = 3  # STA: activation complete
_OBJ_MOVING = 0
_OBJ_OUTER_STOP = 1  # stopped by something while opening


def _check_int(obj: object, name: str, low: int, high: int) -> None:
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ParameterError(name, value, f"must be an integer within [{low}, {high}]")


def _check_float(obj: object, name: str, low: float, high: float) -> None:
    value = getattr(obj, name)
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or not low < float(value) <= high:
        raise ParameterError(name, value, f"must be within ({low}, {high}]")


@dataclass(frozen=True, kw_only=True)
class RobotiqParams:
    """A Robotiq 2F behind its URCap socket; positions, speed and force in Robotiq units 0-255."""

    port: int = ROBOTIQ_PORT
    speed: int = 128  # [0-255] finger speed; lower is gentler near a person
    force: int = 100  # [0-255] grip force
    open_position: int = 0  # [0-255] POS commanded to open (0 = fully open)
    closed_position: int = 255  # [0-255] POS commanded to close (stops on the object)
    poll_cycles: int = 5  # cycles between state requests (one in flight at a time)
    timeout_s: float = 1.0  # [s] connect, activation step, and longest wait for an answer
    activation_timeout_s: float = 10.0  # [s] for the activation stroke

    def __post_init__(self) -> None:
        _check_int(self, "port", 1, 65535)
        for name in ("speed", "force", "open_position", "closed_position"):
            _check_int(self, name, 0, 255)
        if self.open_position >= self.closed_position:
            raise ParameterError(
                "open_position", self.open_position, "must be below closed_position"
            )
        _check_int(self, "poll_cycles", 1, 500)
        _check_float(self, "timeout_s", 0.0, 30.0)
        _check_float(self, "activation_timeout_s", 0.0, 60.0)


@dataclass(frozen=True, kw_only=True)
class ToolOutputParams:
    """A gripper on a tool digital output: which pin, which level closes it, how long it takes."""

    pin: int = 0  # tool digital output 0 or 1
    closed_level: bool = True  # the output level that closes the gripper
    actuation_s: float = 0.5  # [s] assumed time to fully close or open (no feedback)

    def __post_init__(self) -> None:
        _check_int(self, "pin", 0, 1)
        if not isinstance(self.closed_level, bool):
            raise ParameterError("closed_level", self.closed_level, "must be true or false")
        _check_float(self, "actuation_s", 0.0, 10.0)


class RobotiqSocketGripper:
    """A Robotiq 2F over the URCap socket at ``host``; see the module docstring."""

    def __init__(
        self,
        host: str,
        params: RobotiqParams | None = None,
        *,
        now: Callable[[], float] = time.monotonic,
    ) -> None:
        self.params = params or RobotiqParams()
        self.address = f"{host}:{self.params.port}"
        self._now = now
        try:
            self._sock: socket.socket | None = socket.create_connection(
                (host, self.params.port), timeout=self.params.timeout_s
            )
        except OSError as exc:
            raise BackendError(
                f"cannot reach the Robotiq gripper at {self.address}: {exc}"
            ) from exc
        try:
            self._activate()
            self._requested = self._get("PRE")
            self._position = self._get("POS")
            self._obj = self._get("OBJ")
        except BaseException:
            self.close()
            raise
        span = self.params.closed_position - self.params.open_position
        self._cmd_closed = self._requested > self.params.open_position + span // 2
        self._taken = True  # the gripper has taken the requested position (PRE matches)
        self._pending: bool | None = None  # a command to send
        self._in_flight: tuple[str, float] | None = None  # (request, sent at)
        self._rotation = ("OBJ", "POS")
        self._next_query = 0
        self._cycles_to_poll = 0
        self._sock.setblocking(False)

    # --- blocking exchange, before the loop -------------------------------------------

    def _exchange(self, request: str) -> str:
        sock = self._require()
        try:
            sock.sendall(request.encode("ascii"))
            data = sock.recv(1024)
        except OSError as exc:  # a timeout included
            raise BackendError(
                f"Robotiq gripper at {self.address} did not answer {request.strip()!r}: {exc}"
            ) from exc
        if not data:
            raise BackendError(f"Robotiq gripper at {self.address} closed the connection")
        return data.decode("ascii", errors="replace").strip()

    def _set(self, **values: int) -> None:
        request = _encode_set(values)
        answer = self._exchange(request)
        if answer != "ack":
            raise BackendError(
                f"Robotiq gripper at {self.address}: {request.strip()!r} got {answer!r}"
            )

    def _get(self, variable: str) -> int:
        answer = self._exchange(f"GET {variable}\n")
        return _decode_get(variable, answer, self.address)

    def _activate(self) -> None:
        """Activate unless already active (activation strokes the fingers: open, close)."""
        if self._get("STA") == _ACTIVATED:
            return
        deadline = self._now() + self.params.activation_timeout_s
        self._set(ACT=0)
        self._set(ATR=0)
        while self._get("ACT") != 0 or self._get("STA") != 0:  # reset taken
            self._wait_or_fail(deadline, "reset")
        self._set(ACT=1)
        while self._get("STA") != _ACTIVATED:
            self._wait_or_fail(deadline, "activate")

    def _wait_or_fail(self, deadline: float, what: str) -> None:
        if self._now() > deadline:
            raise BackendError(f"Robotiq gripper at {self.address} did not {what} in time")
        time.sleep(0.01)

    # --- non-blocking, inside the loop ------------------------------------------------

    def command(self, closed: bool) -> None:
        """Ask the fingers to close (True) or open (False); sent on the next :meth:`poll`."""
        closed = bool(closed)
        if closed != self._cmd_closed:
            self._pending = closed
            self._cmd_closed = closed
            self._taken = False
            self._obj = _OBJ_MOVING  # until a reading taken after the command says otherwise

    def poll(self) -> None:
        """Collect an answer if one has arrived; send the next command or state request."""
        sock = self._require()
        if self._in_flight is not None:
            request, sent_at = self._in_flight
            try:
                data = sock.recv(1024)
            except OSError as exc:
                if not isinstance(exc, BlockingIOError):
                    raise BackendError(f"Robotiq gripper at {self.address}: {exc}") from exc
                if self._now() - sent_at > self.params.timeout_s:
                    raise BackendError(
                        f"Robotiq gripper at {self.address} did not answer {request.strip()!r}"
                    ) from None
                return
            if not data:
                raise BackendError(f"Robotiq gripper at {self.address} closed the connection")
            self._in_flight = None
            self._handle(request, data.decode("ascii", errors="replace").strip())
        if self._pending is not None:
            target = self.params.closed_position if self._pending else self.params.open_position
            self._pending = None
            self._send(
                _encode_set(
                    {"POS": target, "SPE": self.params.speed, "FOR": self.params.force, "GTO": 1}
                )
            )
            return
        self._cycles_to_poll -= 1
        if self._cycles_to_poll > 0:
            return
        self._cycles_to_poll = self.params.poll_cycles
        variable = "PRE" if not self._taken else self._rotation[self._next_query]
        if self._taken:
            self._next_query = (self._next_query + 1) % len(self._rotation)
        self._send(f"GET {variable}\n")

    def _send(self, request: str) -> None:
        try:
            self._require().sendall(request.encode("ascii"))
        except OSError as exc:
            raise BackendError(f"Robotiq gripper at {self.address}: sending failed: {exc}") from exc
        self._in_flight = (request, self._now())

    def _handle(self, request: str, answer: str) -> None:
        if request.startswith("SET"):
            if answer != "ack":
                raise BackendError(
                    f"Robotiq gripper at {self.address}: {request.strip()!r} got {answer!r}"
                )
            return
        variable = request.split()[1]
        value = _decode_get(variable, answer, self.address)
        if variable == "PRE":
            self._taken = value == self._target_position()
        elif variable == "POS":
            self._position = value
        elif variable == "OBJ" and self._taken:  # an answer from before the command is stale
            self._obj = value

    def _target_position(self) -> int:
        return self.params.closed_position if self._cmd_closed else self.params.open_position

    @property
    def state(self) -> GripperState:
        """CLOSING/OPENING until the gripper has taken the command and stopped, then CLOSED/OPEN.

        Stopped by something while opening (OBJ 1) stays OPENING: the fingers are not open.
        """
        settled = self._taken and self._obj != _OBJ_MOVING and self._pending is None
        if self._cmd_closed:
            return GripperState.CLOSED if settled else GripperState.CLOSING
        if settled and self._obj != _OBJ_OUTER_STOP:
            return GripperState.OPEN
        return GripperState.OPENING

    @property
    def opening(self) -> float:
        """0 closed .. 1 open, from the last POS reading (fully closed is 255)."""
        return min(1.0, max(0.0, 1.0 - self._position / 255.0))

    @property
    def commanded_closed(self) -> bool:
        return self._cmd_closed

    def _require(self) -> socket.socket:
        if self._sock is None:
            raise BackendError(f"Robotiq gripper at {self.address} is disconnected")
        return self._sock

    def close(self) -> None:
        """Close the socket; the fingers stay where they are."""
        if self._sock is not None:
            sock, self._sock = self._sock, None
            sock.close()


def _encode_set(values: dict[str, int]) -> str:
    """``SET VAR v VAR v ...\\n``, the URCap's multi-variable set, values as integers."""
    return "SET " + " ".join(f"{name} {int(value)}" for name, value in values.items()) + "\n"


def _decode_get(variable: str, answer: str, address: str) -> int:
    parts = answer.split()
    if len(parts) != 2 or parts[0] != variable or not parts[1].lstrip("-").isdigit():
        raise BackendError(f"Robotiq gripper at {address}: GET {variable} got {answer!r}")
    return int(parts[1])


class ToolOutputGripper:
    """A gripper on a tool digital output, driven through ``RTDEIOInterface``.

    ``io`` is the ``rtde_io.RTDEIOInterface`` (anything with ``setToolDigitalOut``); states
    come from the command's age on the backend's clock ``t_s`` against ``actuation_s``.
    """

    def __init__(
        self, io: Any, params: ToolOutputParams | None = None, *, closed: bool = True
    ) -> None:
        self.params = params or ToolOutputParams()
        self._io = io
        self._cmd_closed = bool(closed)
        self._since_s = -math.inf  # settled in its initial state

    def command(self, closed: bool, t_s: float) -> None:
        """Set the output level for ``closed`` at backend time ``t_s`` [s] (only on a change)."""
        closed = bool(closed)
        if closed == self._cmd_closed:
            return
        level = self.params.closed_level if closed else not self.params.closed_level
        if self._io.setToolDigitalOut(self.params.pin, level) is False:
            raise BackendError(f"setToolDigitalOut({self.params.pin}, {level}) failed")
        self._cmd_closed = closed
        self._since_s = t_s

    def state(self, t_s: float) -> tuple[GripperState, float]:
        """(state, opening 0 closed .. 1 open) at backend time ``t_s`` [s], assumed linear."""
        progress = min(1.0, max(0.0, (t_s - self._since_s) / self.params.actuation_s))
        if self._cmd_closed:
            return (
                GripperState.CLOSED if progress >= 1.0 else GripperState.CLOSING
            ), 1.0 - progress
        return (GripperState.OPEN if progress >= 1.0 else GripperState.OPENING), progress

    @property
    def commanded_closed(self) -> bool:
        return self._cmd_closed
