"""The viewer: a viser server showing an episode live from a feed, or a log played back.

:class:`Viewer` holds one viser server with the scene (:mod:`handover.view.scene`) and the
panel (:mod:`handover.view.panel`), and two ways to drive them at the display's rate (30
frames per second of wall-clock time): :meth:`Viewer.play` plays a log back under the time
slider's clock; :meth:`Viewer.follow` shows the latest frame that arrived from a live feed
(:mod:`handover.view.feed`) until the episode's process sends its finished log (or closes the
feed). Nothing goes back to the episode.

Run as a module, this is the viewer process of ``handover demo --view``
(:mod:`handover.view.live` starts it): it reads the feed from ``--feed-fd``, reports its URL on
``--status-fd`` once it listens, follows the episode, then plays its log until it is ended
(SIGINT or SIGTERM). It runs at a lower scheduling priority than the episode.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from pathlib import Path

import viser

from handover.record.reader import read_episode
from handover.view.feed import FeedReader, ViewSetup, frame_from_payload
from handover.view.frame import ViewFrame
from handover.view.panel import PlaybackControls, StatePanel
from handover.view.playback import LogPlayback, PlayerClock
from handover.view.scene import HandoverScene

#: Wall-clock seconds between two displayed frames.
FRAME_PERIOD_S = 1.0 / 30.0
#: The live viewer process's scheduling priority below the episode's (``nice``).
VIEWER_NICENESS = 10


class Viewer:
    """One viser server on ``host:port`` (port 0: any free one) with the handover scene."""

    def __init__(self, host: str, port: int, setup: ViewSetup) -> None:
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.gui.configure_theme(
            control_width="medium", show_logo=False, show_share_button=False
        )
        self.scene = HandoverScene(self.server, setup)
        self.panel = StatePanel(self.server.gui, setup)

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def show(self, frame: ViewFrame) -> None:
        self.scene.show(frame)
        self.panel.show(frame)

    def play(self, playback: LogPlayback, stop: threading.Event | None = None) -> None:
        """Play ``playback`` under the slider's clock until ``stop`` is set (or forever)."""
        clock = PlayerClock(playback.duration_s)
        controls = PlaybackControls(self.server.gui, clock)
        shown: float | None = None
        tick = time.monotonic()
        while stop is None or not stop.is_set():
            now = time.monotonic()
            with controls.lock:
                t_s = clock.advance(now - tick)
            tick = now
            if t_s != shown:
                self.show(playback.frame_at(t_s))
                controls.sync()
                shown = t_s
            time.sleep(FRAME_PERIOD_S)

    def follow(self, reader: FeedReader) -> Path | None:
        """Show the live feed's latest frame, 30 times a second; returns the finished log's
        path when the episode sends it, None when the feed closes without one."""
        while not reader.closed:
            latest = None
            log: Path | None = None
            for kind, payload in reader.read(FRAME_PERIOD_S):
                if kind == "frame":
                    latest = payload
                elif kind == "log":
                    log = Path(payload)
            if latest is not None:
                self.show(frame_from_payload(latest))
            if log is not None:
                return log
        return None

    def close(self) -> None:
        self.server.stop()


def _read_setup(reader: FeedReader, timeout_s: float = 30.0) -> ViewSetup:
    """The feed's first message: the episode's set-up."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not reader.closed:
        for kind, payload in reader.read(0.1):
            if kind == "setup":
                return ViewSetup(**payload)
    return ViewSetup()


def _terminate(signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """The viewer process of ``handover demo --view``."""
    parser = argparse.ArgumentParser(description="the live viewer process")
    parser.add_argument("--feed-fd", type=int, required=True)
    parser.add_argument("--status-fd", type=int, required=True)
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8080)
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, _terminate)
    # A display: it yields the cores to the control loop and the log's writer.
    os.nice(VIEWER_NICENESS)
    reader = FeedReader(args.feed_fd)
    viewer = Viewer(args.host, args.port, _read_setup(reader))
    try:
        os.write(args.status_fd, f"ready {viewer.url}\n".encode())
        os.close(args.status_fd)
        log = viewer.follow(reader)
        if log is not None and log.exists():
            viewer.play(LogPlayback(read_episode(log)))
        else:
            while True:  # the episode ended without a log: keep its last frame on show
                time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
