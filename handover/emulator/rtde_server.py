"""The emulated controller's RTDE server (port 30004): handshake, recipes, data packages.

Each connection is an :class:`RtdeSession`: it answers the protocol version (2), the
controller version, the output setup (one recipe, id 1, the real type of each field or
``NOT_FOUND``) and input setups (ids 1, 2, ... per connection; ``IN_USE`` for a field
another connection already writes), start and pause, and applies input data packages to
the controller's registers. After every controller tick :meth:`RtdeServer.publish` sends
each started connection its output recipe at the frequency it asked for (up to 500 Hz),
without ever blocking the tick: a client that stops reading loses packets, never the stream.

Input data packages wait in a queue per connection and the tick applies them, one per
connection and tick, oldest first (:meth:`RtdeServer.apply_inputs`).

A packet that breaks the protocol (unknown command, wrong payload, unknown recipe) is
answered with an error text message and the connection keeps being served; a packet whose
size field is impossible ends that connection (the byte stream cannot be resynchronised).
Other connections are not affected.
"""

from __future__ import annotations

import collections
import logging
import socket
import struct
import threading
from collections.abc import Callable

from handover.emulator import rtde_protocol as rtde
from handover.emulator.controller import EmulatedController
from handover.emulator.tcp_service import Session, TcpService

_LOG = logging.getLogger(__name__)
RTDE_PORT = 30004
#: The controller's tick rate: the highest output frequency [Hz].
MAX_FREQUENCY_HZ = 500.0
#: Input packages a connection may have waiting (1 s at 500 Hz) before the oldest are
#: applied all at once: well over any stall of the emulator's own clock.
MAX_BACKLOG = 500


class RtdeSession(Session):
    """One RTDE client."""

    def __init__(self, sock: socket.socket, peer: str, service: TcpService, server: RtdeServer):
        super().__init__(sock, peer, service)
        self.server = server
        self.controller = server.controller
        self.output: rtde.Recipe | None = None
        self.frequency_hz = MAX_FREQUENCY_HZ
        self._getters: list[Callable[[], object]] = []
        self.inputs: dict[int, rtde.Recipe] = {}
        self._next_input_id = 1
        self.started = False
        self._phase = 0.0
        self.protocol_errors = 0
        #: Input data packages not applied yet (the tick applies them, oldest first).
        self.pending: collections.deque[dict[str, object]] = collections.deque()

    # --- reading -------------------------------------------------------------------------

    def serve(self) -> None:
        self.controller.report("client_connected", interface="rtde", peer=self.peer)
        reader = rtde.PacketReader()
        try:
            while True:
                data = self.recv()
                if not data:
                    return
                try:
                    for command, payload in reader.feed(data):
                        self._handle_safely(command, payload)
                except rtde.ProtocolError as exc:  # framing lost: end this connection
                    self._protocol_error(f"{exc}; closing the connection")
                    return
        finally:
            self.started = False
            self.server.release(self)
            self.controller.report("client_disconnected", interface="rtde", peer=self.peer)

    def _handle_safely(self, command: int, payload: bytes) -> None:
        try:
            self._handle(command, payload)
        except rtde.ProtocolError as exc:
            self._protocol_error(str(exc))

    def _protocol_error(self, message: str) -> None:
        self.protocol_errors += 1
        _LOG.warning("RTDE %s: protocol error: %s", self.peer, message)
        self.controller.report("protocol_error", message=message, peer=self.peer)
        self.send(rtde.text_message(message, "RTDE", rtde.ERROR_MESSAGE))

    def _handle(self, command: int, payload: bytes) -> None:
        if command == rtde.REQUEST_PROTOCOL_VERSION:
            if len(payload) != 2:
                raise rtde.ProtocolError(
                    f"request protocol version: {len(payload)}-byte payload, expected 2"
                )
            (version,) = struct.unpack(">H", payload)
            self.send(rtde.bool_reply(command, version == rtde.PROTOCOL_VERSION))
        elif command == rtde.GET_URCONTROL_VERSION:
            self.send(rtde.controller_version_reply(self.controller.identity.controller_version))
        elif command == rtde.TEXT_MESSAGE:
            text = payload[1 : 1 + payload[0]] if payload else b""
            self.controller.report(
                "client_message", peer=self.peer, message=text.decode("utf-8", "replace")
            )
        elif command == rtde.SETUP_OUTPUTS:
            self._setup_outputs(payload)
        elif command == rtde.SETUP_INPUTS:
            self._setup_inputs(payload)
        elif command == rtde.START:
            self.started = True
            self.send(rtde.bool_reply(command, True))
        elif command == rtde.PAUSE:
            self.started = False
            self.send(rtde.bool_reply(command, True))
        elif command == rtde.DATA_PACKAGE:
            self._data_package(payload)
        else:
            raise rtde.ProtocolError(f"unknown RTDE command {command}")

    def _setup_outputs(self, payload: bytes) -> None:
        if len(payload) < 9:
            raise rtde.ProtocolError("setup outputs: expected a frequency (>d) and field names")
        (frequency,) = struct.unpack(">d", payload[:8])
        if not 0.0 < frequency <= MAX_FREQUENCY_HZ:
            raise rtde.ProtocolError(
                f"setup outputs: frequency {frequency} Hz outside (0, {MAX_FREQUENCY_HZ:.0f}]"
            )
        names = rtde.parse_names(payload[8:])
        getters = [self.controller.getter(n) for n in names]
        types = tuple(
            rtde.OUTPUT_TYPES[n] if n in rtde.OUTPUT_TYPES and g is not None else rtde.NOT_FOUND
            for n, g in zip(names, getters, strict=True)
        )
        recipe = rtde.Recipe(1, names, types)
        if recipe.valid:
            with self.controller.lock:
                self.output = recipe
                self._getters = [g for g in getters if g is not None]
                self.frequency_hz = frequency
                self._phase = 1.0  # the first package goes out on the next tick
        self.send(rtde.setup_reply(rtde.SETUP_OUTPUTS, recipe.recipe_id, types))

    def _setup_inputs(self, payload: bytes) -> None:
        names = rtde.parse_names(payload)
        types = tuple(self.server.input_type(self, n) for n in names)
        recipe_id = self._next_input_id if all(t in rtde.TYPE_FORMATS for t in types) else 0
        recipe = rtde.Recipe(recipe_id, names, types)
        if recipe_id:
            self._next_input_id += 1
            self.inputs[recipe_id] = recipe
            self.server.claim(self, names)
        self.send(rtde.setup_reply(rtde.SETUP_INPUTS, recipe_id, types))

    def _data_package(self, payload: bytes) -> None:
        if not payload:
            raise rtde.ProtocolError("data package without a recipe id")
        recipe = self.inputs.get(payload[0])
        if recipe is None:
            raise rtde.ProtocolError(
                f"data package for input recipe {payload[0]}, which this connection has not "
                f"set up (it has {sorted(self.inputs) or 'none'})"
            )
        values = recipe.unpack(payload[1:])
        with self.server.arrived:
            self.pending.append(values)
            self.server.arrived.notify_all()

    # --- writing -------------------------------------------------------------------------

    def due(self) -> bool:
        """Whether this tick carries a package for this client (its frequency)."""
        if not self.started or self.output is None:
            return False
        self._phase += self.frequency_hz / MAX_FREQUENCY_HZ
        if self._phase >= 1.0 - 1e-9:
            self._phase -= 1.0
            return True
        return False

    def package(self) -> bytes:
        assert self.output is not None
        return self.output.pack([getter() for getter in self._getters])


class RtdeServer:
    """The RTDE port of one emulated controller."""

    def __init__(self, controller: EmulatedController, host: str, port: int = RTDE_PORT):
        self.controller = controller
        self._owners: dict[str, RtdeSession] = {}
        #: Notified when an input package arrives (the lockstep clock waits on it).
        self.arrived = threading.Condition()
        self.service = TcpService(
            "rtde", host, port, lambda sock, peer, svc: RtdeSession(sock, peer, svc, self)
        )

    def input_type(self, session: RtdeSession, name: str) -> str:
        type_name = rtde.INPUT_TYPES.get(name, rtde.NOT_FOUND)
        owner = self._owners.get(name)
        if type_name != rtde.NOT_FOUND and owner is not None and owner is not session:
            if not owner.closed:
                return rtde.IN_USE
        return type_name

    def claim(self, session: RtdeSession, names: tuple[str, ...]) -> None:
        for name in names:
            self._owners[name] = session

    def release(self, session: RtdeSession) -> None:
        for name in [n for n, s in self._owners.items() if s is session]:
            del self._owners[name]

    def apply_inputs(self) -> None:
        """Apply each connection's oldest pending input package (called once per tick).

        One package per tick keeps a client's stream in order even when packages arrive
        in bursts; a backlog (a client on its own clock, ahead of a controller that paused)
        drains at two a tick; beyond :data:`MAX_BACKLOG` waiting packages the oldest are
        applied together, as registers that overwrite each other."""
        for session in self.service.live_sessions():
            if not isinstance(session, RtdeSession):
                continue
            pending = session.pending
            # A client paced by its own clock gets ahead of a controller that paused: two a
            # tick drain its backlog (targets two cycles apart: well within the servo's speed).
            count = (1 if len(pending) <= 2 else 2) + max(0, len(pending) - MAX_BACKLOG)
            for _ in range(min(count, len(pending))):
                self.controller.write_inputs(pending.popleft())

    def wait_for_input(self, timeout_s: float) -> bool:
        """Wait until some input package is waiting; False after ``timeout_s``."""
        with self.arrived:
            return self.arrived.wait_for(lambda: self.backlog() > 0, timeout_s)

    def backlog(self) -> int:
        """Input packages waiting over all connections."""
        return sum(
            len(s.pending) for s in self.service.live_sessions() if isinstance(s, RtdeSession)
        )

    def publish(self) -> None:
        """Send every started client its data package if this tick is due (never blocks)."""
        outgoing: list[tuple[RtdeSession, bytes]] = []
        with self.controller.lock:
            for session in self.service.live_sessions():
                if session.closed or not isinstance(session, RtdeSession):
                    continue
                if session.due():
                    outgoing.append((session, session.package()))
        for session, data in outgoing:
            session.send_nowait(data)

    def stop(self) -> None:
        self.service.stop()
