"""A TCP server on one port of the emulated controller: accepts clients, one thread each.

Each of the controller's interfaces (dashboard, RTDE, script ports, Robotiq URCap) is a
:class:`TcpService` with its own session class. Sockets stay blocking; :meth:`stop` (and
:meth:`close_sessions`) shut them down, which wakes every thread blocked in ``accept`` or
``recv``. Writes that must never block the controller's tick (RTDE data packages) go through
:meth:`Session.send_nowait`.
"""

from __future__ import annotations

import abc
import logging
import socket
import threading
from collections.abc import Callable

_LOG = logging.getLogger(__name__)


class Session(abc.ABC):
    """One client connection; subclasses implement :meth:`serve` (runs in its own thread)."""

    def __init__(self, sock: socket.socket, peer: str, service: TcpService) -> None:
        self.sock = sock
        self.peer = peer
        self.service = service
        self.closed = False
        self._write_lock = threading.Lock()
        self._pending = b""  # the unsent tail of a non-blocking write
        self.dropped_writes = 0

    @abc.abstractmethod
    def serve(self) -> None:
        """Answer the client until it or :meth:`close` ends the connection."""

    def recv(self, size: int = 65536) -> bytes:
        """The next bytes from the client; b"" once it or :meth:`close` ended the connection."""
        try:
            return self.sock.recv(size)
        except OSError:
            return b""

    def send(self, data: bytes) -> bool:
        """Send all of ``data`` (blocking); False if the connection is gone."""
        with self._write_lock:
            try:
                if self._pending:
                    self.sock.sendall(self._pending)
                    self._pending = b""
                self.sock.sendall(data)
                return True
            except OSError:
                return False

    def send_nowait(self, data: bytes) -> bool:
        """Send ``data`` without blocking, whole or not at all (a packet is never cut in the
        stream): if the client's socket buffer is full, the packet is dropped. False when
        dropped or the connection is gone."""
        with self._write_lock:
            try:
                if self._pending:
                    sent = self.sock.send(self._pending, socket.MSG_DONTWAIT)
                    self._pending = self._pending[sent:]
                    if self._pending:
                        self.dropped_writes += 1
                        return False
                sent = self.sock.send(data, socket.MSG_DONTWAIT)
                if sent < len(data):
                    self._pending = data[sent:]  # finished before the next packet
                return True
            except BlockingIOError:
                self.dropped_writes += 1
                return False
            except OSError:
                return False

    def close(self) -> None:
        """End the connection (wakes :meth:`recv`)."""
        if self.closed:
            return
        self.closed = True
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()


class TcpService:
    """Listens on ``(host, port)`` and serves each client with ``session_factory``."""

    def __init__(
        self,
        name: str,
        host: str,
        port: int,
        session_factory: Callable[[socket.socket, str, TcpService], Session],
    ) -> None:
        self.name = name
        self.host = host
        self.port = port
        self._factory = session_factory
        self.sessions: list[Session] = []
        self._lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self._accepting = True
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._listener.bind((host, port))
        except OSError as exc:
            self._listener.close()
            raise OSError(f"{name}: cannot listen on {host}:{port}: {exc}") from exc
        self._listener.listen(8)
        self._thread = threading.Thread(
            target=self._accept_loop, name=f"emulator-{name}-accept", daemon=True
        )
        self._thread.start()

    def _accept_loop(self) -> None:
        while True:
            try:
                sock, addr = self._listener.accept()
            except OSError:
                return  # stopped
            if not self._accepting:
                sock.close()
                continue
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            session = self._factory(sock, f"{addr[0]}:{addr[1]}", self)
            thread = threading.Thread(
                target=self._run, args=(session,), name=f"emulator-{self.name}", daemon=True
            )
            with self._lock:
                self.sessions.append(session)
                self._threads = [t for t in self._threads if t.is_alive()]
                self._threads.append(thread)
            thread.start()

    def _run(self, session: Session) -> None:
        try:
            session.serve()
        except Exception:  # a session's bug must not take the service down
            _LOG.exception("%s session %s failed", self.name, session.peer)
        finally:
            session.close()
            with self._lock:
                if session in self.sessions:
                    self.sessions.remove(session)

    def live_sessions(self) -> list[Session]:
        with self._lock:
            return list(self.sessions)

    def set_accepting(self, accepting: bool) -> None:
        """Refuse (close at once) new clients while False: a cut cable."""
        self._accepting = accepting

    def close_sessions(self) -> None:
        for session in self.live_sessions():
            session.close()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop listening, end every session, join the threads."""
        try:
            self._listener.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self._listener.close()
        self.close_sessions()
        self._thread.join(timeout_s)
        with self._lock:
            threads = list(self._threads)
        for thread in threads:
            thread.join(timeout_s)
