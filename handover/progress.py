"""What an episode shows on the terminal as it runs: state changes, gesture events, status."""

from __future__ import annotations

from typing import TextIO

import numpy as np

from handover.loop import HandoverLoop
from handover.record.cycle import CycleRecord


class Progress:
    """State changes and gesture events as they happen, and a live one-line status."""

    def __init__(self, stream: TextIO | None, name: str) -> None:
        self._stream = stream
        self._name = name
        self._tty = bool(stream is not None and stream.isatty())
        self._last_status = -1.0

    def update(self, record: CycleRecord, state: str, loop: HandoverLoop) -> None:
        if self._stream is None:
            return
        lines = []
        if record.chart_state is not None:
            lines.append(f"{record.t_s:8.3f} s  state   -> {record.chart_state}")
        for event in record.events:
            tag = " (revised)" if event.revision else ""
            lines.append(f"{record.t_s:8.3f} s  gesture {event.kind:6s} {event.gesture.value}{tag}")
        if lines:
            self._clear()
            self._stream.write("\n".join(lines) + "\n")
        if self._tty and record.t_s - self._last_status >= 0.1:
            self._last_status = record.t_s
            force = float(np.linalg.norm(record.wrench_contact_sensor[:3]))
            self._stream.write(
                f"\r{self._name}: t {record.t_s:6.2f} s | {state:12s} | "
                f"{loop.detector.current.value:10s} | contact {force:5.1f} N | "
                f"held {record.held_mass_kg:5.2f} kg "
            )
            self._stream.flush()

    def _clear(self) -> None:
        if self._tty and self._stream is not None:
            self._stream.write("\r\033[K")

    def close(self) -> None:
        self._clear()
