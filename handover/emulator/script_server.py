"""The emulated controller's script ports (30003 and 30002): programs in URScript text.

ur-rtde's ``ScriptClient`` keeps a connection to port 30003 open and writes its whole
control script on it (``def rtde_control(): ... end``). A program is complete when a line
``end`` at the start of a line closes the ``def``/``sec`` that opened it; the controller then
starts it (:meth:`EmulatedController.start_program`), which stops the program running before,
as a real controller does. Single script lines outside a ``def`` (a client's ad-hoc commands)
are reported and not run.
"""

from __future__ import annotations

import re
import socket

from handover.emulator.controller import EmulatedController
from handover.emulator.tcp_service import Session, TcpService

SCRIPT_PORTS = (30003, 30002)
_OPENS = re.compile(r"^(def|sec)\s+\w+\s*\(\s*\)\s*:")
#: The longest program accepted [bytes] (ur-rtde's control script is about 60 kB).
MAX_PROGRAM_BYTES = 1_000_000


class ScriptSession(Session):
    """One client of a script port."""

    def __init__(
        self, sock: socket.socket, peer: str, service: TcpService, controller: EmulatedController
    ) -> None:
        super().__init__(sock, peer, service)
        self.controller = controller

    def serve(self) -> None:
        c = self.controller
        c.report("client_connected", interface=f"script {self.service.port}", peer=self.peer)
        lines: list[str] = []
        partial = ""
        size = 0
        try:
            while True:
                data = self.recv()
                if not data:
                    return
                size += len(data)
                if size > MAX_PROGRAM_BYTES:
                    c.report("program_not_run", message=f"program over {MAX_PROGRAM_BYTES} bytes")
                    return
                text = partial + data.decode("utf-8", errors="replace")
                *complete, partial = text.split("\n")
                for line in complete:
                    if not lines and not _OPENS.match(line):
                        if line.strip():
                            c.report(
                                "program_not_run",
                                message=f"script line outside a program: {line.strip()!r}",
                            )
                        continue
                    lines.append(line)
                    if line.rstrip() == "end":
                        c.start_program("\n".join(lines) + "\n", self.service.port)
                        lines, size = [], 0
        finally:
            c.report("client_disconnected", interface=f"script {self.service.port}", peer=self.peer)


class ScriptServer:
    """The script ports of one emulated controller."""

    def __init__(self, controller: EmulatedController, host: str, ports=SCRIPT_PORTS) -> None:
        self.services = [
            TcpService(
                f"script-{port}",
                host,
                port,
                lambda sock, peer, svc: ScriptSession(sock, peer, svc, controller),
            )
            for port in ports
        ]

    def stop(self) -> None:
        for service in self.services:
            service.stop()
