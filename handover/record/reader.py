"""Reading the episode log back: an MCAP file of :mod:`handover.record.writer` as arrays.

:func:`read_episode` reads a log into an :class:`EpisodeLog` of arrays and lists in the order
they were written, for tests, the timeline plot and replay; a file that is missing or is not
an episode log raises :class:`~handover.errors.EpisodeFileError`.

The file is read record by record from its start (mcap's record classes, no index): a log
whose writer was killed before it wrote the summary, index and footer (SIGKILL, power loss)
is read up to the last complete record that reached the disk, and :attr:`EpisodeLog.end`
says where it ends. Damage inside the file (a chunk that does not decompress or fails its
CRC, a record that makes no sense) is an :class:`~handover.errors.EpisodeFileError` naming
the byte offset.
"""

from __future__ import annotations

import io
import json
import struct
import zlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata

from handover.errors import EpisodeFileError
from handover.record import schemas
from perception.gestures import LABELS, Gesture, GestureEvent
from robot.backend import GripperState, RobotState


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
    #: The motion state the detector received (/detector/motion): times [s] and (n, 4) rows
    #: in perception.motion.MOTION_COLUMNS order (inertial force [N], flange speed [m/s]).
    motion_t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    motion: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    #: None for a complete file; else where a file cut short ends (what reached the disk).
    end: str | None = None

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


#: MCAP's magic bytes, at the start and the end of a complete file.
_MAGIC = b"\x89MCAP0\r\n"
#: The largest chunk a log may declare, uncompressed [bytes] (the recorder writes 64 KiB).
MAX_CHUNK_B = 64 * 2**20
_RECORD_HEAD = struct.Struct("<BQ")
#: A message record's channel id and log time (then its sequence and publish time), and the
#: size of its fixed part before the data (the MCAP spec's layout).
_MESSAGE_HEAD = struct.Struct("<H4xQ")
_MESSAGE_FIXED_B = 22


@dataclass
class _Contents:
    """What the data section holds, as read from its start."""

    rows: dict[str, list[tuple[float, dict[str, Any]]]]
    metadata: dict[str, Any]
    end: str | None  # None: complete (data end, footer and magic found)


def read_episode(path: str | Path) -> EpisodeLog:
    """Read an episode log written by :class:`~handover.record.writer.EpisodeRecorder`,
    also one cut short (see the module docstring).

    Raises :class:`EpisodeFileError` if the file is missing, damaged or not an episode MCAP.
    """
    p = Path(path)
    if p.is_dir():
        raise EpisodeFileError(f"{p}: is a folder, expected an episode log (episode.mcap)")
    try:
        with p.open("rb") as stream:
            contents = _read_contents(p, stream, p.stat().st_size)
    except FileNotFoundError:
        raise EpisodeFileError(f"{p}: no such episode log") from None
    except OSError as exc:
        raise EpisodeFileError(f"{p}: cannot read: {exc.strerror or exc}") from None
    episode = contents.metadata.get("episode")
    if not isinstance(episode, dict) or episode.get("format") != schemas.FORMAT["format"]:
        if contents.end is not None and not contents.metadata:
            raise EpisodeFileError(f"{p}: cut short before its first records ({contents.end})")
        raise EpisodeFileError(f"{p}: not a haptic-handover episode log")
    try:
        return _assemble(p, contents.rows, contents.metadata, contents.end)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise EpisodeFileError(f"{p}: a message of an unexpected shape ({exc!r})") from None


def _read_contents(path: Path, stream: IO[bytes], size: int) -> _Contents:
    """The messages of the episode topics and the metadata records, in file order."""
    if stream.read(len(_MAGIC)) != _MAGIC:
        raise EpisodeFileError(f"{path}: not a readable episode MCAP (no MCAP magic at its start)")
    rows: dict[str, list[tuple[float, dict[str, Any]]]] = {t.name: [] for t in schemas.TOPICS}
    metadata: dict[str, Any] = {}
    topics: dict[int, str] = {}
    offset = len(_MAGIC)
    last_t_s = 0.0
    while True:
        head = stream.read(_RECORD_HEAD.size)
        if len(head) < _RECORD_HEAD.size:
            return _Contents(rows, metadata, _cut_short(path, offset, size, last_t_s))
        opcode, length = _RECORD_HEAD.unpack(head)
        if offset + _RECORD_HEAD.size + length > size:  # its end never reached the disk
            return _Contents(rows, metadata, _cut_short(path, offset, size, last_t_s))
        body = stream.read(length)
        try:
            if opcode == Opcode.CHUNK:
                for t_s in _chunk_messages(_record(Chunk, body), topics, rows):
                    last_t_s = t_s
            elif opcode == Opcode.CHANNEL:
                channel = _record(Channel, body)
                topics[channel.id] = channel.topic
            elif opcode == Opcode.MESSAGE:
                added = _add_message(Message.read(_data(body), length), topics, rows)
                last_t_s = added if added is not None else last_t_s
            elif opcode == Opcode.METADATA:
                record = _record(Metadata, body)
                if "json" in record.metadata:
                    metadata[record.name] = json.loads(record.metadata["json"])
            elif opcode == Opcode.DATA_END:
                stream.seek(size - len(_MAGIC))
                complete = stream.read(len(_MAGIC)) == _MAGIC
                end = None if complete else _cut_short(path, offset, size, last_t_s)
                return _Contents(rows, metadata, end)
        except EpisodeFileError:
            raise
        except (McapError, ValueError, KeyError, TypeError, struct.error, RuntimeError) as exc:
            raise EpisodeFileError(
                f"{path}: not a readable episode MCAP: the record at byte {offset} "
                f"(opcode {opcode}) is damaged ({exc})"
            ) from None
        offset += _RECORD_HEAD.size + length


def _cut_short(path: Path, offset: int, size: int, last_t_s: float) -> str:
    """The note for a file whose writer never finished it."""
    del path
    return (
        f"the log ends at byte {offset} of {size} without its summary, index and footer "
        f"(its writer was stopped before finishing it); the last message that reached the "
        f"disk is at t = {last_t_s:.3f} s"
    )


def _data(body: bytes) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(body))


def _record(kind: Any, body: bytes) -> Any:
    return kind.read(_data(body))


def _chunk_messages(
    chunk: Chunk, topics: dict[int, str], rows: dict[str, list[tuple[float, dict[str, Any]]]]
) -> Iterator[float]:
    """Decompress ``chunk`` (bounded, CRC checked) and add its messages; yields their times."""
    if not 0 <= chunk.uncompressed_size <= MAX_CHUNK_B:
        raise ValueError(f"a chunk of {chunk.uncompressed_size} bytes (at most {MAX_CHUNK_B})")
    if chunk.compression == "lz4":
        import lz4.frame

        decompressor = lz4.frame.LZ4FrameDecompressor()
        data = decompressor.decompress(chunk.data, max_length=chunk.uncompressed_size + 1)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ValueError(f"unsupported chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ValueError(f"chunk holds {len(data)} bytes, declares {chunk.uncompressed_size}")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    position, size = 0, len(data)
    while position < size:
        opcode, length = _RECORD_HEAD.unpack_from(data, position)
        start = position + _RECORD_HEAD.size
        position = start + length
        if position > size:
            raise ValueError("a record runs past its chunk's end")
        if opcode == Opcode.MESSAGE:
            channel_id, log_time_ns = _MESSAGE_HEAD.unpack_from(data, start)
            topic = topics.get(channel_id)
            if topic is None:
                raise ValueError(f"a message on channel {channel_id}, never declared")
            if topic in rows:
                t_s = log_time_ns / 1e9
                rows[topic].append((t_s, json.loads(data[start + _MESSAGE_FIXED_B : position])))
                yield t_s
        elif opcode == Opcode.CHANNEL:
            channel = _record(Channel, data[start:position])
            topics[channel.id] = channel.topic


def _add_message(
    message: Message, topics: dict[int, str], rows: dict[str, list[tuple[float, dict[str, Any]]]]
) -> float | None:
    """Add an episode topic's message to ``rows``; return its time [s] (None: another topic)."""
    topic = topics.get(message.channel_id)
    if topic not in rows:
        if topic is None:
            raise ValueError(f"a message on channel {message.channel_id}, never declared")
        return None
    t_s = message.log_time / 1e9
    rows[topic].append((t_s, json.loads(message.data)))
    return t_s


def _assemble(
    path: Path,
    rows: dict[str, list[tuple[float, dict[str, Any]]]],
    metadata: dict[str, Any],
    end: str | None = None,
) -> EpisodeLog:
    per_cycle = ("/wrench/raw", "/wrench/contact", "/joint_states", "/cycle")
    if end is not None:  # cut short: maybe in the middle of a cycle's messages
        n = min(len(rows[t]) for t in per_cycle)
        for t in per_cycle:
            del rows[t][n:]
    raw, contact, joints, cycle = (rows[t] for t in per_cycle)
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
        motion_t_s=np.array([t for t, _ in rows["/detector/motion"]], dtype=float),
        motion=_nan_array(
            [_xyz(m["inertial_force"]) + [m["flange_speed"]] for _, m in rows["/detector/motion"]],
            4,
        ),
        end=end,
    )


def _without_stamp(message: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in message.items() if k != "timestamp"}
