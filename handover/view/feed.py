"""The live viewer's feed: a frame every 16th cycle to the viewer process, never waiting.

:class:`ViewerFeed` is what the episode driver hands each cycle record to, beside the
recorder (``write(record)``, ``close()``). It follows every record with a
:class:`~handover.view.frame.FrameTracker` (a few attribute checks) and, every
:data:`EVERY_CYCLES`-th cycle (31 Hz of episode time at 500 Hz, the display's rate), pickles
one :class:`~handover.view.frame.ViewFrame` into a pipe to the viewer process.

The pipe's writing end is non-blocking and each message is at most ``PIPE_BUF`` (4096) bytes,
which a pipe writes whole or not at all: when the viewer lags and the pipe is full, or the
viewer is gone, the frame is dropped and counted (:attr:`ViewerFeed.dropped`); no cycle ever
waits for the viewer, and nothing comes back from it. What the episode does is the same with
a feed or without one, bit for bit (a test compares the two).

Wire format: a 4-byte little-endian length, then a pickled ``(kind, payload)`` tuple: kind
``"frame"`` with the frame's field values in :data:`FRAME_FIELDS` order, ``"setup"`` with a
:class:`ViewSetup`'s dict (first), or ``"log"`` with the episode log's path once it is
finished (the viewer then plays it back).
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import select
import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from handover.record.cycle import CycleRecord
from handover.view.frame import FrameTracker, ViewFrame

#: Cycles between two frames sent: 31 frames per second of episode time at 500 Hz.
EVERY_CYCLES = 16
#: Writes of at most this many bytes to a pipe are atomic (POSIX; 4096 on Linux).
PIPE_BUF = getattr(select, "PIPE_BUF", 512)
_HEADER = struct.Struct("<I")
FRAME_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(ViewFrame))


@dataclass(frozen=True, slots=True)
class ViewSetup:
    """What a viewer draws besides the frames: the episode's handover pose and the thresholds
    its panel measures the release gate against (from the scenario and the controller
    configuration, or a log's ``setup`` metadata)."""

    scenario: str = ""
    handover_position_m: tuple[float, float, float] | None = None
    orientation_rpy: tuple[float, float, float] | None = None
    min_lift_n: float | None = None
    min_pull_n: float | None = None
    min_load_share: float | None = None
    fast_lift_n: float | None = None
    fast_rise_n: float | None = None
    fast_window_s: float | None = None
    dwell_s: float | None = None
    person_direction_xy: tuple[float, float] | None = None

    @classmethod
    def from_metadata(cls, setup: dict[str, Any] | None) -> ViewSetup:
        """From an episode log's ``setup`` metadata (``handover.episode.episode_metadata``)."""
        if not isinstance(setup, dict):
            return cls()
        gate = (setup.get("controller") or {}).get("gate") or {}
        person = (setup.get("controller") or {}).get("person_direction_xy")

        def vector(value: Any, n: int) -> Any:
            ok = isinstance(value, list | tuple) and len(value) == n
            return tuple(float(v) for v in value) if ok else None

        def number(value: Any) -> float | None:
            return float(value) if isinstance(value, int | float) else None

        return cls(
            scenario=str(setup.get("scenario", "")),
            handover_position_m=vector(setup.get("handover_position_m"), 3),
            orientation_rpy=vector(setup.get("orientation_rpy"), 3),
            min_lift_n=number(gate.get("min_lift_n")),
            min_pull_n=number(gate.get("min_pull_n")),
            min_load_share=number(gate.get("min_load_share")),
            fast_lift_n=number(gate.get("fast_lift_n")),
            fast_rise_n=number(gate.get("fast_rise_n")),
            fast_window_s=number(gate.get("fast_window_s")),
            dwell_s=number(gate.get("dwell_s")),
            person_direction_xy=vector(person, 2),
        )


def encode(kind: str, payload: Any) -> bytes:
    """One message on the wire (length prefix and pickle)."""
    body = pickle.dumps((kind, payload), protocol=pickle.HIGHEST_PROTOCOL)
    return _HEADER.pack(len(body)) + body


def frame_payload(frame: ViewFrame) -> tuple[Any, ...]:
    return tuple(getattr(frame, name) for name in FRAME_FIELDS)


def frame_from_payload(payload: tuple[Any, ...]) -> ViewFrame:
    return ViewFrame(**dict(zip(FRAME_FIELDS, payload, strict=True)))


class ViewerFeed:
    """The loop's side of the feed: writes frames to the pipe ``fd`` without ever blocking.

    ``fd`` is the writing end of a pipe (the feed owns it: :meth:`close` closes it).
    """

    def __init__(self, fd: int, every_cycles: int = EVERY_CYCLES) -> None:
        os.set_blocking(fd, False)
        self._fd: int | None = fd
        self._every = every_cycles
        self._tracker = FrameTracker()
        self._cycles = 0
        self.sent = 0
        self.dropped = 0

    def write(self, record: CycleRecord) -> None:
        """Follow one cycle; every ``every_cycles``-th one, send its frame if the pipe has
        room (else drop it)."""
        self._tracker.update(record)
        n = self._cycles
        self._cycles = n + 1
        if n % self._every or self._fd is None:
            return
        data = encode("frame", frame_payload(self._tracker.frame(record)))
        if len(data) > PIPE_BUF:  # would not be atomic: a reader could see half of it
            self.dropped += 1
            return
        try:
            os.write(self._fd, data)
            self.sent += 1
        except BlockingIOError:  # the pipe is full: the viewer lags
            self.dropped += 1
        except OSError:  # the viewer is gone (EPIPE): stop sending
            self.dropped += 1
            self._close_fd()

    def send(self, kind: str, payload: Any, timeout_s: float = 5.0) -> bool:
        """Send a control message (``setup``, ``log``) whole, waiting up to ``timeout_s`` for
        room; outside the loop only. Returns False if the viewer did not take it."""
        if self._fd is None:
            return False
        data = memoryview(encode(kind, payload))
        deadline = time.monotonic() + timeout_s
        while data:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([], [self._fd], [], left)[1]:
                return False
            try:
                data = data[os.write(self._fd, data) :]
            except BlockingIOError:
                continue
            except OSError:
                self._close_fd()
                return False
        return True

    def close(self) -> None:
        """Close the pipe (the viewer sees its end); safe to call twice."""
        self._close_fd()

    def _close_fd(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)


class FeedReader:
    """The viewer's side: reassembles the messages arriving on the pipe ``fd``."""

    def __init__(self, fd: int) -> None:
        self._fd = fd
        self._buffer = bytearray()
        self.closed = False

    def fileno(self) -> int:
        return self._fd

    def read(self, timeout_s: float) -> Iterator[tuple[str, Any]]:
        """The messages that arrive within ``timeout_s`` (all that are waiting, at least)."""
        if self.closed:
            time.sleep(timeout_s)
            return
        if select.select([self._fd], [], [], timeout_s)[0]:
            chunk = os.read(self._fd, 1 << 16)
            if not chunk:
                self.closed = True  # the episode's process closed the feed
            self._buffer += chunk
        while len(self._buffer) >= _HEADER.size:
            (n,) = _HEADER.unpack_from(self._buffer)
            if len(self._buffer) < _HEADER.size + n:
                break
            body = bytes(self._buffer[_HEADER.size : _HEADER.size + n])
            del self._buffer[: _HEADER.size + n]
            kind, payload = pickle.loads(body)
            yield kind, payload
