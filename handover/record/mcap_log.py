"""The episode log: every control cycle written to an MCAP file, and read back.

:class:`EpisodeRecorder` takes the loop's :class:`~handover.record.cycle.CycleRecord` each
2 ms cycle and writes the fixed topics of :mod:`handover.record.schemas` as JSON messages
(chunked, LZ4-compressed), stamped with the episode time; ``write_metadata`` stores the
scenario, configuration and summary as MCAP metadata records (one per key, its value as
JSON under ``"json"``). Use it as a context manager: the file is finished (summary, index,
footer) on any exit, an exception included, so a crashed episode still opens in Foxglove.

:func:`read_episode` reads a log back into an :class:`EpisodeLog` of arrays and lists in
the order they were written, for tests, the timeline plot and replay.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import struct
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Self

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import MessageIndex
from mcap.writer import CompressionType, Writer

from handover.errors import HandoverError, UserError
from handover.record import foxglove_scene, foxglove_schemas, schemas
from handover.record.background import WriterProcess
from handover.record.cycle import CycleRecord
from perception.gestures import LABELS, Gesture, GestureEvent
from robot.backend import GripperState, RobotState

try:  # mcap compresses chunks with lz4 when it is importable (an mcap dependency)
    import lz4.frame  # noqa: F401

    _COMPRESSION = CompressionType.LZ4
except ImportError:  # pragma: no cover - depends on the environment
    _COMPRESSION = CompressionType.NONE

#: Small chunks bound the stall of a chunk flush (compression + index) to a fraction of a
#: cycle instead of tens of milliseconds for mcap's default 1 MiB.
_CHUNK_SIZE_B = 64 * 1024

#: Written as the ``episode`` metadata record of every log.
FORMAT = {"format": "haptic-handover/episode", "version": 1}


class RecordingError(HandoverError):
    """The recorder was used after it was closed."""


class EpisodeFileError(UserError):
    """A file given as an episode log is missing or is not one."""


def _json_default(value: Any) -> Any:
    """JSON for what json cannot write itself; a log never fails the loop over a type."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, enum.Enum):
        return value.value
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    if isinstance(value, set | frozenset):
        return sorted(value, key=str)
    return str(value)


def _finite(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None`` (JSON null)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, np.ndarray):
        return _finite(value.tolist())
    if isinstance(value, np.generic):
        return _finite(value.item())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _finite(dataclasses.asdict(value))
    return value


def _encode(message: Any) -> bytes:
    try:  # fast path: everything finite
        text = json.dumps(message, separators=(",", ":"), allow_nan=False, default=_json_default)
    except ValueError:
        text = json.dumps(
            _finite(message), separators=(",", ":"), allow_nan=False, default=_json_default
        )
    return text.encode()


def _changed(new: dict[str, Any], last: dict[str, Any] | None) -> bool:
    if last is None:
        return True
    try:
        return bool(new != last)
    except ValueError:  # arrays inside: compare them by value
        return _encode(new) != _encode(last)


def _vec3(values: list[float]) -> dict[str, float]:
    return {"x": values[0], "y": values[1], "z": values[2]}


def _time_ns(t_s: float) -> int:
    if not (math.isfinite(t_s) and t_s >= 0.0):
        raise ValueError(f"t_s = {t_s!r}: episode time must be finite and >= 0")
    return round(t_s * 1e9)


_HOT_TOPICS = ("/wrench/raw", "/wrench/contact", "/joint_states", "/cycle")

# The per-cycle topics as %-templates, used only when every number of the cycle is finite.
# "%.17g" is valid JSON, round-trips every double exactly (17 significant digits), and costs
# about half of repr (which json.dumps uses); the templates skip json's dict walking too.
_F = "%.17g"
_V3 = '{"x":' + _F + ',"y":' + _F + ',"z":' + _F + "}"
_A6 = "[" + ",".join([_F] * 6) + "]"
_STAMP = '{"timestamp":{"sec":%d,"nsec":%d},'
_WRENCH_T = _STAMP + '"frame_id":"sensor","force":' + _V3 + ',"torque":' + _V3
_RAW_T = _WRENCH_T + "}"
_CONTACT_T = _WRENCH_T + ',"force_base":' + _V3 + "}"
_JOINTS_T = (
    _STAMP
    + '"name":'
    + json.dumps(schemas.JOINT_NAMES, separators=(",", ":"))
    + ',"position":'
    + _A6
    + ',"velocity":'
    + _A6
    + ',"position_cmd":'
    + _A6
    + "}"
)
_CYCLE_T = _STAMP + '"compute_us":' + _F + ',"held_mass_kg":' + _F + "}"


def _hot_messages(record: CycleRecord, sec: int, nsec: int) -> tuple[bytes, bytes, bytes, bytes]:
    """The JSON of /wrench/raw, /wrench/contact, /joint_states and /cycle for one cycle."""
    raw = record.wrench_raw_sensor.tolist()
    contact = record.wrench_contact_sensor.tolist()
    base = record.force_contact_base_n.tolist()
    q = record.q_rad.tolist()
    dq = record.dq_rad_s.tolist()
    q_cmd = record.q_cmd_rad.tolist()
    compute_us = float(record.compute_us)
    mass_kg = float(record.held_mass_kg)
    total = sum(raw) + sum(contact) + sum(base) + sum(q) + sum(dq) + sum(q_cmd)
    if math.isfinite(total + compute_us + mass_kg):
        return (
            (_RAW_T % (sec, nsec, *raw)).encode(),
            (_CONTACT_T % (sec, nsec, *contact, *base)).encode(),
            (_JOINTS_T % (sec, nsec, *q, *dq, *q_cmd)).encode(),
            (_CYCLE_T % (sec, nsec, compute_us, mass_kg)).encode(),
        )
    stamp = {"sec": sec, "nsec": nsec}
    return (
        _encode(
            {
                "timestamp": stamp,
                "frame_id": "sensor",
                "force": _vec3(raw),
                "torque": _vec3(raw[3:]),
            }
        ),
        _encode(
            {
                "timestamp": stamp,
                "frame_id": "sensor",
                "force": _vec3(contact),
                "torque": _vec3(contact[3:]),
                "force_base": _vec3(base),
            }
        ),
        _encode(
            {
                "timestamp": stamp,
                "name": schemas.JOINT_NAMES,
                "position": q,
                "velocity": dq,
                "position_cmd": q_cmd,
            }
        ),
        _encode({"timestamp": stamp, "compute_us": compute_us, "held_mass_kg": mass_kg}),
    )


#: An MCAP message record's fixed part: opcode, record length, channel id, sequence,
#: log time, publish time (the spec's little-endian layout; the data follows).
_MESSAGE_RECORD = struct.Struct("<BQHIQQ")
_MESSAGE_OPCODE = 0x05
_MESSAGE_FIXED_B = 22  # channel id + sequence + two times


class _ChunkAppender:
    """Appends messages straight into the mcap writer's open chunk.

    ``Writer.add_message`` costs about 9 us a message (a record object, a field-by-field
    record builder, two seeks); the four 500 Hz topics made it the recorder's largest cost.
    This writes the same bytes with one ``struct`` pack and keeps the same chunk index and
    statistics, so the file is byte-identical (a test compares the two). It reaches into the
    writer's private state (mcap 1.x); when that is not there, ``available`` is False and the
    recorder uses ``add_message``.
    """

    def __init__(self, writer: Writer) -> None:
        self._writer = writer
        self._chunk = getattr(writer, "_Writer__chunk_builder", None)
        self._stats = getattr(writer, "_Writer__statistics", None)
        self._finalize = getattr(writer, "_Writer__maybe_finalize_chunk", None)
        builder = getattr(self._chunk, "record_writer", None)
        self.available = (
            self._chunk is not None
            and self._stats is not None
            and callable(self._finalize)
            and hasattr(builder, "_buffer")
            and hasattr(self._chunk, "message_indices")
            and hasattr(self._stats, "channel_message_counts")
        )

    def add(self, channel_id: int, time_ns: int, sequence: int, data: bytes) -> None:
        """One message, log and publish time ``time_ns``; call :meth:`flush` after each."""
        chunk, stats = self._chunk, self._stats
        assert chunk is not None and stats is not None
        buffer = chunk.record_writer._buffer
        offset = buffer.tell()
        buffer.write(
            _MESSAGE_RECORD.pack(
                _MESSAGE_OPCODE,
                _MESSAGE_FIXED_B + len(data),
                channel_id,
                sequence,
                time_ns,
                time_ns,
            )
        )
        buffer.write(data)
        index = chunk.message_indices.get(channel_id)
        if not index:
            index = chunk.message_indices[channel_id] = MessageIndex(channel_id, [])
        index.records.append((time_ns, offset))
        if chunk.num_messages == 0:
            chunk.message_start_time = time_ns
        else:
            chunk.message_start_time = min(chunk.message_start_time, time_ns)
        chunk.message_end_time = max(chunk.message_end_time, time_ns)
        chunk.num_messages += 1
        if stats.message_count == 0:
            stats.message_start_time = time_ns
        else:
            stats.message_start_time = min(time_ns, stats.message_start_time)
        stats.message_end_time = max(time_ns, stats.message_end_time)
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1

    def flush(self) -> None:
        """Close the chunk when it has grown past the writer's chunk size (as mcap does)."""
        assert self._finalize is not None
        self._finalize()


class EpisodeRecorder:
    """Writes one episode to ``path`` (``.mcap``); see the module docstring.

    ``background`` (default): the encoding and writing run in a child process
    (:mod:`handover.record.background`), so a cycle costs the loop a few microseconds instead
    of ~90; the file is the same byte for byte. ``fast_append``: append the 500 Hz messages
    straight into mcap's chunk (:class:`_ChunkAppender`); off only to compare with mcap's own.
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
        self._writer.add_metadata("episode", {"json": json.dumps(FORMAT)})
        appender = _ChunkAppender(self._writer)
        self._appender = appender if fast_append and appender.available else None
        self._hot_channels = tuple(self._channels[topic] for topic in _HOT_TOPICS)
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
            self._channels[topic], log_time_ns, _encode(message), log_time_ns, seq
        )

    def write(self, record: CycleRecord) -> None:
        """Write one cycle: the 500 Hz topics always, the others when they carry news."""
        if self._process is not None:
            _time_ns(record.t_s)  # a bad time fails here, in the loop, not in the child
            self._process.write(record)
            self.cycles += 1
            return
        if self._stream is None:
            raise RecordingError(f"{self.path}: the recorder is closed")
        ns = _time_ns(record.t_s)
        sec, nsec = divmod(ns, 1_000_000_000)
        stamp = {"sec": sec, "nsec": nsec}
        seq = self.cycles  # every hot topic has one message per cycle
        messages = _hot_messages(record, sec, nsec)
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
        if record.truth is not None and _changed(record.truth, self._last_truth):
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
                    str(name): value if isinstance(value, str) else json.loads(_encode(value))
                    for name, value in metadata.items()
                }
            )
            return
        if self._stream is None:
            raise RecordingError(f"{self.path}: the recorder is closed")
        for name, value in metadata.items():
            if isinstance(value, str) and value.lstrip()[:1] in ("{", "["):
                try:
                    value = json.loads(value)
                except ValueError:
                    pass  # just a string that starts with a bracket
            self._writer.add_metadata(str(name), {"json": _encode(value).decode()})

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


def _nan_array(rows: list[list[Any]], width: int) -> np.ndarray:
    """Rows as a float array (JSON null back to NaN), shape (n, width)."""
    if not rows:
        return np.zeros((0, width))
    return np.array(rows, dtype=float).reshape(len(rows), width)


def _xyz(v: Mapping[str, Any]) -> list[Any]:
    return [v["x"], v["y"], v["z"]]


@dataclass
class EpisodeLog:
    """An episode read back; per-cycle arrays share ``t_s`` [s], everything in write order.

    Wrenches are [fx, fy, fz (N), tx, ty, tz (Nm)] in the sensor frame; NaN where the sensor
    gave no finite value. ``events`` hold the detector's own event times; ``event_emit_t_s``
    the cycle times at which they were emitted.
    """

    path: Path
    topic_counts: dict[str, int]
    t_s: np.ndarray
    wrench_raw_sensor: np.ndarray
    wrench_contact_sensor: np.ndarray
    force_contact_base_n: np.ndarray
    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    q_cmd_rad: np.ndarray
    compute_us: np.ndarray
    held_mass_kg: np.ndarray
    gripper_t_s: np.ndarray
    gripper_state: list[str]
    gripper_opening: np.ndarray
    gripper_cmd_closed: np.ndarray
    probabilities_t_s: np.ndarray
    probabilities: np.ndarray  # (n, len(LABELS)) in LABELS order
    events: list[GestureEvent]
    event_emit_t_s: np.ndarray
    states: list[tuple[float, str]]
    gate: list[tuple[float, dict[str, Any]]]
    truth: list[tuple[float, dict[str, Any]]]
    notes: list[tuple[float, str]]
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def state_names(self) -> list[str]:
        """The chart's states in the order it entered them."""
        return [state for _, state in self.states]

    @property
    def summary(self) -> dict[str, Any]:
        """The ``summary`` metadata record (empty if the episode wrote none)."""
        value = self.metadata.get("summary")
        return value if isinstance(value, dict) else {}

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1]) if len(self.t_s) else 0.0

    def robot_states(self) -> Iterator[RobotState]:
        """What the backend reported each cycle, rebuilt: the input a replay feeds the loop.

        Joints [rad], [rad/s] and the raw wrench (sensor frame) of each cycle; the gripper as
        its last message at or before that cycle (``/gripper`` is written on change).
        """
        idx = np.searchsorted(self.gripper_t_s, self.t_s, side="right") - 1
        for i, t_s in enumerate(self.t_s):
            g = int(idx[i])
            gripper = GripperState(self.gripper_state[g]) if g >= 0 else GripperState.OPEN
            opening = float(self.gripper_opening[g]) if g >= 0 else 1.0
            yield RobotState(
                float(t_s),
                self.q_rad[i],
                self.dq_rad_s[i],
                self.wrench_raw_sensor[i],
                gripper,
                opening,
            )


def read_episode(path: str | Path) -> EpisodeLog:
    """Read an episode log written by :class:`EpisodeRecorder`.

    Raises :class:`EpisodeFileError` if the file is missing or not an episode MCAP.
    """
    p = Path(path)
    rows: dict[str, list[tuple[float, dict[str, Any]]]] = {t.name: [] for t in schemas.TOPICS}
    metadata: dict[str, Any] = {}
    try:
        with p.open("rb") as stream:
            reader = make_reader(stream)
            for _, channel, message in reader.iter_messages(log_time_order=False):
                if channel.topic in rows:
                    rows[channel.topic].append((message.log_time / 1e9, json.loads(message.data)))
            for record in reader.iter_metadata():
                if "json" in record.metadata:
                    metadata[record.name] = json.loads(record.metadata["json"])
    except FileNotFoundError:
        raise EpisodeFileError(f"{p}: no such episode log") from None
    except (McapError, ValueError, KeyError, EOFError, OSError) as exc:
        raise EpisodeFileError(f"{p}: not a readable episode MCAP ({exc})") from None
    if metadata.get("episode", {}).get("format") != FORMAT["format"]:
        raise EpisodeFileError(f"{p}: not a haptic-handover episode log")
    return _assemble(p, rows, metadata)


def _assemble(
    path: Path, rows: dict[str, list[tuple[float, dict[str, Any]]]], metadata: dict[str, Any]
) -> EpisodeLog:
    raw, contact, joints, cycle = (
        rows[t] for t in ("/wrench/raw", "/wrench/contact", "/joint_states", "/cycle")
    )
    n = len(joints)
    if not (len(raw) == len(contact) == len(cycle) == n):
        raise EpisodeFileError(f"{path}: per-cycle topics disagree in length")
    gripper = rows["/gripper"]
    probs = rows["/gesture/probabilities"]
    events = rows["/gesture/events"]
    return EpisodeLog(
        path=path,
        topic_counts={topic: len(msgs) for topic, msgs in rows.items()},
        t_s=np.array([t for t, _ in joints], dtype=float),
        wrench_raw_sensor=_nan_array([_xyz(m["force"]) + _xyz(m["torque"]) for _, m in raw], 6),
        wrench_contact_sensor=_nan_array(
            [_xyz(m["force"]) + _xyz(m["torque"]) for _, m in contact], 6
        ),
        force_contact_base_n=_nan_array([_xyz(m["force_base"]) for _, m in contact], 3),
        q_rad=_nan_array([m["position"] for _, m in joints], 6),
        dq_rad_s=_nan_array([m["velocity"] for _, m in joints], 6),
        q_cmd_rad=_nan_array([m["position_cmd"] for _, m in joints], 6),
        compute_us=np.array([m["compute_us"] for _, m in cycle], dtype=float),
        held_mass_kg=np.array([m["held_mass_kg"] for _, m in cycle], dtype=float),
        gripper_t_s=np.array([t for t, _ in gripper], dtype=float),
        gripper_state=[m["state"] for _, m in gripper],
        gripper_opening=np.array([m["opening"] for _, m in gripper], dtype=float),
        gripper_cmd_closed=np.array([m["cmd_closed"] for _, m in gripper], dtype=bool),
        probabilities_t_s=np.array([t for t, _ in probs], dtype=float),
        probabilities=_nan_array([[m[label] for label in LABELS] for _, m in probs], len(LABELS)),
        events=[
            GestureEvent(
                t_s=m["event_t_s"],
                kind=m["kind"],
                gesture=Gesture(m["gesture"]),
                confidence=m["confidence"],
                revision=m["revision"],
            )
            for _, m in events
        ],
        event_emit_t_s=np.array([t for t, _ in events], dtype=float),
        states=[(t, m["state"]) for t, m in rows["/chart/state"]],
        gate=[(t, _without_stamp(m)) for t, m in rows["/release_gate"]],
        truth=[(t, _without_stamp(m)) for t, m in rows["/truth"]],
        notes=[(t, m["message"]) for t, m in rows["/log"]],
        metadata=metadata,
    )


def _without_stamp(message: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in message.items() if k != "timestamp"}
