"""Writing the episode log: every control cycle to an MCAP file.

:class:`EpisodeRecorder` takes the loop's :class:`~handover.record.cycle.CycleRecord` each
2 ms cycle and writes the fixed topics of :mod:`handover.record.schemas` as JSON messages
(:mod:`handover.record.encoding`; chunked, LZ4-compressed), stamped with the episode time;
``write_metadata`` stores the scenario, configuration and summary as MCAP metadata records
(one per key, its value as JSON under ``"json"``). Use it as a context manager: the file is
finished (summary, index, footer) on any exit, an exception included, so a crashed episode
still opens in Foxglove. :mod:`handover.record.reader` reads the file back.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Self

from mcap.writer import CompressionType, Writer

from handover.errors import RecorderClosedError
from handover.record import foxglove_scene, foxglove_schemas, schemas
from handover.record.background import WriterProcess
from handover.record.chunk_appender import ChunkAppender
from handover.record.cycle import CycleRecord
from handover.record.encoding import HOT_TOPICS, changed, encode, hot_messages, time_ns
from perception.gestures import LABELS

try:  # mcap compresses chunks with lz4 when it is importable (an mcap dependency)
    import lz4.frame  # noqa: F401

    _COMPRESSION = CompressionType.LZ4
except ImportError:  # pragma: no cover - depends on the environment
    _COMPRESSION = CompressionType.NONE

#: Small chunks bound the stall of a chunk flush (compression + index) to a fraction of a
#: cycle instead of tens of milliseconds for mcap's default 1 MiB.
_CHUNK_SIZE_B = 64 * 1024


class EpisodeRecorder:
    """Writes one episode to ``path`` (``.mcap``); see the module docstring.

    ``background`` (default): the encoding and writing run in a child process
    (:mod:`handover.record.background`), so a cycle costs the loop a few microseconds instead
    of ~90; the file is the same byte for byte. ``fast_append``: append the 500 Hz messages
    straight into mcap's chunk (:class:`ChunkAppender`); off only to compare with mcap's own.
    ``start_method``: how the child starts (default fork where available; "spawn" for a
    process with sockets of its own, e.g. connected to a real arm).
    """

    def __init__(
        self,
        path: str | Path,
        fast_append: bool = True,
        background: bool = True,
        start_method: str | None = None,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.cycles = 0
        self._process: WriterProcess | None = None
        if background:
            self.path.open("wb").close()  # a path that cannot be written fails here, at once
            self._process = WriterProcess(self.path, fast_append, start_method)
            self._stream: IO[bytes] | None = None
            return
        self._stream = self.path.open("wb")
        self._writer = Writer(self._stream, chunk_size=_CHUNK_SIZE_B, compression=_COMPRESSION)
        self._writer.start(profile="", library="haptic-handover")
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        for topic in (*schemas.TOPICS, *foxglove_schemas.TOPICS):
            schema_id = self._writer.register_schema(
                topic.schema_name, "jsonschema", topic.schema_bytes()
            )
            self._channels[topic.name] = self._writer.register_channel(
                topic.name, "json", schema_id
            )
            self._sequence[topic.name] = 0
        self._writer.add_metadata("episode", {"json": json.dumps(schemas.FORMAT)})
        appender = ChunkAppender(self._writer)
        self._appender = appender if fast_append and appender.available else None
        self._hot_channels = tuple(self._channels[topic] for topic in HOT_TOPICS)
        self._last_gripper: tuple[str, float, bool] | None = None
        self._last_state: str | None = None
        self._last_truth: dict[str, Any] | None = None
        self._foxglove = foxglove_scene.FoxgloveScene()  # the 3D panel's topics, 50 Hz

    @property
    def closed(self) -> bool:
        return self._stream is None and self._process is None

    def _add(self, topic: str, log_time_ns: int, message: dict[str, Any]) -> None:
        seq = self._sequence[topic]
        self._sequence[topic] = seq + 1
        self._writer.add_message(
            self._channels[topic], log_time_ns, encode(message), log_time_ns, seq
        )

    def write(self, record: CycleRecord) -> None:
        """Write one cycle: the 500 Hz topics always, the others when they carry news."""
        if self._process is not None:
            time_ns(record.t_s)  # a bad time fails here, in the loop, not in the child
            self._process.write(record)
            self.cycles += 1
            return
        if self._stream is None:
            raise RecorderClosedError(f"{self.path}: the recorder is closed")
        ns = time_ns(record.t_s)
        sec, nsec = divmod(ns, 1_000_000_000)
        stamp = {"sec": sec, "nsec": nsec}
        seq = self.cycles  # every hot topic has one message per cycle
        messages = hot_messages(record, sec, nsec)
        if self._appender is not None:
            for channel, data in zip(self._hot_channels, messages, strict=True):
                self._appender.add(channel, ns, seq, data)
                self._appender.flush()
        else:
            for channel, data in zip(self._hot_channels, messages, strict=True):
                self._writer.add_message(channel, ns, data, ns, seq)
        gripper = (record.gripper, float(record.gripper_opening), bool(record.gripper_cmd_closed))
        if gripper != self._last_gripper:
            self._last_gripper = gripper
            self._add(
                "/gripper",
                ns,
                {
                    "timestamp": stamp,
                    "state": gripper[0],
                    "opening": gripper[1],
                    "cmd_closed": gripper[2],
                },
            )
        if record.probabilities is not None:
            probs = {label: float(record.probabilities.get(label, 0.0)) for label in LABELS}
            self._add("/gesture/probabilities", ns, {"timestamp": stamp, **probs})
        for event in record.events:
            self._add(
                "/gesture/events",
                ns,
                {
                    "timestamp": stamp,
                    "event_t_s": event.t_s,
                    "kind": event.kind,
                    "gesture": event.gesture.value,
                    "confidence": event.confidence,
                    "revision": event.revision,
                },
            )
        if record.chart_state is not None and record.chart_state != self._last_state:
            self._last_state = record.chart_state
            self._add("/chart/state", ns, {"timestamp": stamp, "state": record.chart_state})
        if record.gate is not None:
            self._add("/release_gate", ns, {**record.gate, "timestamp": stamp})
        if record.truth is not None and changed(record.truth, self._last_truth):
            self._last_truth = dict(record.truth)
            self._add("/truth", ns, {**record.truth, "timestamp": stamp})
        for note in record.notes:
            self._add(
                "/log",
                ns,
                {
                    "timestamp": stamp,
                    "level": schemas.LOG_LEVEL_INFO,
                    "message": note,
                    "name": "controller",
                    "file": "",
                    "line": 0,
                },
            )
        for topic, message in self._foxglove.messages(record):
            self._add(topic, ns, message)
        self.cycles += 1

    def write_metadata(self, metadata: Mapping[str, Any]) -> None:
        """Store each key (e.g. ``scenario``, ``config``, ``summary``) as a metadata record.

        A value is any JSON-able object; a string holding a JSON object or array is taken as
        that object. A key written twice is kept twice; :func:`read_episode` returns the last.
        """
        if self._process is not None:  # as JSON values: anything JSON-able, pickled or not
            self._process.write_metadata(
                {
                    str(name): value if isinstance(value, str) else json.loads(encode(value))
                    for name, value in metadata.items()
                }
            )
            return
        if self._stream is None:
            raise RecorderClosedError(f"{self.path}: the recorder is closed")
        for name, value in metadata.items():
            if isinstance(value, str) and value.lstrip()[:1] in ("{", "["):
                try:
                    value = json.loads(value)
                except ValueError:
                    pass  # just a string that starts with a bracket
            self._writer.add_metadata(str(name), {"json": encode(value).decode()})

    def close(self) -> None:
        """Finish the file (summary, index, footer) and close it; safe to call twice."""
        if self._process is not None:
            process, self._process = self._process, None
            process.close()
            return
        if self._stream is None:
            return
        stream, self._stream = self._stream, None
        try:
            self._writer.finish()
        finally:
            stream.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
