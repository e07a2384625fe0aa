"""The emulator's ground-truth log: what really happened, in JSON lines (``truth.jsonl``).

Every line is one event ``{"event": NAME, "t": world time [s], "timestamp": controller
time [s], ...}``. World time restarts at 0 each time a scenario is loaded (event
``world_loaded``); the controller's RTDE ``timestamp`` does not. Events: ``world_loaded``,
``truth`` (the person and the object whenever they change: ``holding``, ``take_start_s``,
``object_attached``, ``object_taken``, ``object_dropped``, ...), ``phase_started``
(transport, present: what the person saw), ``gripper_command``, ``sensor_fault``,
``script_started`` / ``script_stopped`` / ``script_error``, ``servo_started``,
``protective_stop``, ``protocol_error``, ``program_not_run``, ``client_connected`` /
``client_disconnected``, ``network_loss``, and ``sample`` every 0.1 s (joints, the true
contact wrench on the sensor, the gripper opening).

:func:`episodes` reads a log back into one :class:`TruthEpisode` per loaded scenario with
the figures the in-process simulation reports: the person's take start, when the gripper
was commanded open, when the object left the fingers and the release latency.
"""

from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float):
        return round(value, 6) if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


class TruthLog:
    """Appends events to ``path`` (thread-safe; each line flushed as written)."""

    def __init__(self, path: Path | None) -> None:
        self.path = path
        self._lock = threading.Lock()
        self._file: IO[str] | None = None
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file = path.open("a", encoding="utf-8")

    def write(self, event: str, fields: dict[str, Any]) -> None:
        if self._file is None:
            return
        line = json.dumps({"event": event, **_plain(fields)})
        with self._lock:
            if self._file is not None:
                self._file.write(line + "\n")
                self._file.flush()

    def close(self) -> None:
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None


@dataclass
class TruthEpisode:
    """One loaded scenario's ground truth, as the log tells it (times in world seconds)."""

    scenario: str
    seed: int
    events: list[dict[str, Any]] = field(default_factory=list)
    t_take_start: float | None = None  # the grab's take start when the gripper was opened
    t_release_cmd: float | None = None  # first command to open the gripper
    t_released: float | None = None  # the object left the fingers
    handed_over: bool | None = None  # True: the person held it then; False: dropped
    protective_stops: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)

    @property
    def release_latency_s(self) -> float | None:
        if self.t_release_cmd is None or self.t_take_start is None:
            return None
        return round(self.t_release_cmd - self.t_take_start, 4)

    @property
    def outcome(self) -> str:
        """What happened to the object: released (handed over), dropped or kept."""
        if self.handed_over is None:
            return "kept"
        return "released" if self.handed_over else "dropped"

    def add(self, event: dict[str, Any]) -> None:
        self.events.append(event)
        name = event["event"]
        if name == "gripper_command" and not event["closed"] and self.t_release_cmd is None:
            self.t_release_cmd = event["t"]
            self.t_take_start = event.get("take_start_s")
        elif name == "truth" and self.t_released is None:
            if event.get("object_taken") or event.get("object_dropped"):
                self.t_released = event["t"]
                self.handed_over = bool(event.get("object_taken"))
        elif name == "protective_stop":
            self.protective_stops.append(str(event.get("reason")))
        elif name in ("script_error", "protocol_error", "program_not_run"):
            self.errors.append(str(event.get("message")))


def episodes(path: Path) -> list[TruthEpisode]:
    """Every scenario loaded in the log at ``path``, in order."""
    found: list[TruthEpisode] = []
    with path.open(encoding="utf-8") as fh:
        for line in fh:
            if not line.strip():
                continue
            event = json.loads(line)
            if event["event"] == "world_loaded":
                found.append(TruthEpisode(str(event["scenario"]), int(event["seed"])))
            if found:
                found[-1].add(event)
    return found
