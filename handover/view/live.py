"""``handover demo --view``: the viewer in its own process, fed by the episode without waiting.

:class:`LiveViewer` starts ``python -m handover.view.server`` with two pipes: the feed (the
episode's :class:`~handover.view.feed.ViewerFeed` writes frames into it, non-blocking) and a
status pipe on which the viewer reports its URL once it listens. The constructor returns then,
before the episode starts, so the first frames are not lost to the viewer's start-up (viser's
import and server take a second or two), and the loop never shares its process with the
viewer's threads. After the episode, :meth:`LiveViewer.show_log` hands the viewer the finished
log to play back; :meth:`LiveViewer.close` ends it.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

from handover.errors import UserError
from handover.view.feed import ViewerFeed, ViewSetup

#: Seconds to wait for the viewer process to listen (it imports viser first).
START_TIMEOUT_S = 60.0


class ViewerStartError(UserError):
    """The viewer process did not start (its reason follows)."""


def require_viser(command: str) -> None:
    """Raise a user error naming the missing extra if viser is not installed."""
    if importlib.util.find_spec("viser") is None:
        raise UserError(
            f"{command} needs the viewer's package viser: pip install -e '.[view]' "
            "(make setup installs it)"
        )


def _stderr_fd() -> int | None:
    try:
        return sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # a replaced stderr (a test's capture)
        return subprocess.DEVNULL


def check_address(host: str, port: int, flag: str = "--port") -> None:
    """Raise a user error unless the viewer could listen on ``host``: viser tries the next port
    again and again when it cannot bind, so a wrong host would hang it. A port in use is no
    error (viser moves on to the next free one)."""
    if not 0 <= port <= 65535:
        raise UserError(f"{flag} {port}: expected 0..65535")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
        family, kind, proto, _, address = infos[0]
        with socket.socket(family, kind, proto) as probe:
            probe.bind((address[0], 0))
    except OSError as exc:
        raise UserError(f"cannot serve the viewer on {host}: {exc.strerror or exc}") from None


class LiveViewer:
    """The viewer process and the feed to it (see the module docstring)."""

    def __init__(self, setup: ViewSetup, host: str = "127.0.0.1", port: int = 8080) -> None:
        require_viser("--view")
        feed_read, feed_write = os.pipe()
        status_read, status_write = os.pipe()
        command = [
            sys.executable,
            "-m",
            "handover.view.server",
            *("--feed-fd", str(feed_read), "--status-fd", str(status_write)),
            *("--host", host, "--port", str(port)),
        ]
        try:
            # stdout to our stderr: ``demo --json`` prints one JSON object on stdout, nothing else
            self._process = subprocess.Popen(
                command,
                pass_fds=(feed_read, status_write),
                stdin=subprocess.DEVNULL,
                stdout=_stderr_fd(),
            )
        finally:
            os.close(feed_read)
            os.close(status_write)
        self.feed = ViewerFeed(feed_write)
        self.feed.send("setup", dataclasses.asdict(setup))
        try:
            self.url = self._wait_ready(status_read)
        except BaseException:
            self.close()
            raise
        finally:
            os.close(status_read)

    def _wait_ready(self, fd: int) -> str:
        deadline = time.monotonic() + START_TIMEOUT_S
        line = b""
        while not line.endswith(b"\n"):
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                raise ViewerStartError(f"the viewer did not start within {START_TIMEOUT_S:.0f} s")
            chunk = os.read(fd, 256)
            if not chunk:
                code = self._process.poll()
                raise ViewerStartError(f"the viewer process ended (exit code {code})")
            line += chunk
        kind, _, url = line.decode().strip().partition(" ")
        if kind != "ready":
            raise ViewerStartError(f"the viewer said {line!r}")
        return url

    def show_log(self, path: Path) -> bool:
        """Hand the viewer the finished episode log to play back."""
        return self.feed.send("log", str(Path(path).resolve()))

    def wait(self) -> int:
        """Wait until the viewer process ends (Ctrl-C ends it); its exit code."""
        return self._process.wait()

    def close(self) -> None:
        """Close the feed and end the viewer process; safe to call twice."""
        self.feed.close()
        if self._process.poll() is None:
            self._process.terminate()
            try:
                self._process.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
