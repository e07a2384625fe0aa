"""Recordings as MCAP files with JSON-encoded messages.

Topics:

- ``/wrench_sensor``: one message per sample, ``{"t_s": float, "wrench": [fx, fy, fz, tx, ty,
  tz], "label": str | null}`` [s, N, Nm], sensor frame (or the recording's ``frame``); log time
  is ``t_s`` in nanoseconds.
- ``/gesture_events``: ``{"onset_s": float, "offset_s": float, "gesture": str}`` per event.

A metadata record ``recording`` holds ``subject_id``, ``with_end_effector``, ``source``,
``frame``, ``name`` and ``fs_hz``. JSON keeps every float exactly, so a file reads back to the
same arrays.

:func:`read_mcap` also reads the episode logs of ``handover demo`` (``episode.mcap``, topics
in docs/recording.md): their compensated contact wrench (``/wrench/contact``, sensor frame)
from the controller's start on (the first ``/chart/state`` message: before it the sensor is
still being zeroed), without the cycles whose reading was not finite (written as ``null``),
as the control loop's detector saw it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import Writer

from perception.errors import RecordingError
from perception.gestures import LABELS, Gesture
from perception.recording import UNLABELLED, Event, Recording, events_from_labels

WRENCH_TOPIC = "/wrench_sensor"
EVENTS_TOPIC = "/gesture_events"
METADATA_NAME = "recording"
#: An episode log's contact wrench and chart state topics (handover.record.schemas).
EPISODE_CONTACT_TOPIC = "/wrench/contact"
EPISODE_STATE_TOPIC = "/chart/state"

_WRENCH_SCHEMA = {
    "type": "object",
    "properties": {
        "t_s": {"type": "number"},
        "wrench": {"type": "array", "items": {"type": "number"}, "minItems": 6, "maxItems": 6},
        "label": {"type": ["string", "null"]},
    },
}
_EVENT_SCHEMA = {
    "type": "object",
    "properties": {
        "onset_s": {"type": "number"},
        "offset_s": {"type": "number"},
        "gesture": {"type": "string"},
    },
}


def write_mcap(path: str | Path, recording: Recording) -> None:
    """Write ``recording`` to an MCAP file (see the module docstring)."""
    p = Path(path)
    try:
        stream = p.open("wb")
    except OSError as exc:
        raise RecordingError(str(p), f"cannot write: {exc.strerror or exc}") from exc
    with stream:
        writer = Writer(stream)
        writer.start(profile="", library="haptic-handover")
        ws = writer.register_schema(
            "handover.WrenchSample", "jsonschema", json.dumps(_WRENCH_SCHEMA).encode()
        )
        es = writer.register_schema(
            "handover.GestureEvent", "jsonschema", json.dumps(_EVENT_SCHEMA).encode()
        )
        wc = writer.register_channel(WRENCH_TOPIC, "json", ws)
        ec = writer.register_channel(EVENTS_TOPIC, "json", es)
        labels = recording.labels.tolist()
        for i, (t, w) in enumerate(
            zip(recording.t_s.tolist(), recording.wrench_sensor.tolist(), strict=True)
        ):
            label = LABELS[labels[i]] if labels[i] >= 0 else None
            data = json.dumps({"t_s": t, "wrench": w, "label": label}).encode()
            stamp = int(round(t * 1e9))
            writer.add_message(wc, log_time=stamp, data=data, publish_time=stamp, sequence=i)
        for k, (onset, offset, gesture) in enumerate(recording.events):
            data = json.dumps(
                {"onset_s": onset, "offset_s": offset, "gesture": gesture.value}
            ).encode()
            stamp = int(round(onset * 1e9))
            writer.add_message(ec, log_time=stamp, data=data, publish_time=stamp, sequence=k)
        writer.add_metadata(
            METADATA_NAME,
            {
                "subject_id": str(recording.subject_id),
                "with_end_effector": json.dumps(recording.with_end_effector),
                "source": recording.source,
                "frame": recording.frame,
                "name": recording.name,
                "fs_hz": repr(recording.fs_hz),
            },
        )
        writer.finish()


def read_mcap(path: str | Path) -> Recording:
    """A recording from an MCAP file written by :func:`write_mcap` (or any file with the same
    topics and message fields), or an episode log's contact wrench (see the module
    docstring). Samples must already be at a constant rate."""
    p = Path(path)
    t_list: list[float] = []
    wrench_list: list[list[float]] = []
    label_list: list[int] = []
    events: list[Event] = []
    contact: list[tuple[float, list[float] | None]] = []
    started_s: float | None = None
    meta: dict[str, str] = {}
    index = {name: i for i, name in enumerate(LABELS)}
    topics = [WRENCH_TOPIC, EVENTS_TOPIC, EPISODE_CONTACT_TOPIC, EPISODE_STATE_TOPIC]
    try:
        with p.open("rb") as stream:
            reader = make_reader(stream)
            for record in reader.iter_metadata():
                if record.name == METADATA_NAME:
                    meta = dict(record.metadata)
            for _, channel, message in reader.iter_messages(topics=topics):
                where = f"{channel.topic} message {message.sequence}"
                try:
                    body = json.loads(message.data)
                    if channel.topic == WRENCH_TOPIC:
                        wrench = [float(v) for v in body["wrench"]]
                        if len(wrench) != 6:
                            raise ValueError("wrench needs 6 values")
                        label = body.get("label")
                        label_list.append(UNLABELLED if label is None else index[label])
                        t_list.append(float(body["t_s"]))
                        wrench_list.append(wrench)
                    elif channel.topic == EVENTS_TOPIC:
                        events.append(
                            (
                                float(body["onset_s"]),
                                float(body["offset_s"]),
                                Gesture(body["gesture"]),
                            )
                        )
                    elif channel.topic == EPISODE_CONTACT_TOPIC:
                        contact.append((message.log_time / 1e9, _episode_wrench(body)))
                    elif started_s is None:
                        started_s = message.log_time / 1e9
                except (ValueError, KeyError, TypeError) as exc:
                    raise RecordingError(str(p), f"{where}: bad message ({exc})") from None
    except OSError as exc:
        raise RecordingError(str(p), f"cannot read: {exc.strerror or exc}") from exc
    except RecordingError:
        raise
    except Exception as exc:  # mcap's, lz4's and struct's errors of a damaged file
        raise RecordingError(
            str(p), f"not a readable MCAP file ({type(exc).__name__}: {exc})"
        ) from exc
    if not t_list and contact:
        return _episode_recording(p, contact, started_s)
    if len(t_list) < 2:
        raise RecordingError(
            str(p),
            f"fewer than two messages on {WRENCH_TOPIC} (a recording) or "
            f"{EPISODE_CONTACT_TOPIC} (an episode log)",
        )
    t_s = np.array(t_list)
    if np.any(np.diff(t_s) <= 0.0):
        bad = int(np.flatnonzero(np.diff(t_s) <= 0.0)[0]) + 1
        raise RecordingError(str(p), f"{WRENCH_TOPIC} message {bad}: time does not increase")
    labels = np.array(label_list, dtype=np.int64)
    if not events and np.all(labels >= 0):
        events = list(events_from_labels(t_s, labels))
    with_ee = json.loads(meta.get("with_end_effector", "null"))
    return Recording(
        t_s=t_s,
        wrench_sensor=np.array(wrench_list),
        labels=labels,
        events=tuple(events),
        subject_id=int(meta.get("subject_id", "-1")),
        with_end_effector=None if with_ee is None else bool(with_ee),
        source=meta.get("source", "mcap"),
        frame=meta.get("frame", "sensor"),
        name=meta.get("name", p.stem),
        fs_hz=float(meta.get("fs_hz", "500.0")),
    )


def _episode_wrench(body: dict[str, object]) -> list[float] | None:
    """An episode log's contact wrench [N, Nm] (sensor frame), None if it was not finite."""
    force, torque = body["force"], body["torque"]
    if not (isinstance(force, dict) and isinstance(torque, dict)):
        raise TypeError("force and torque must be objects")
    values = [force["x"], force["y"], force["z"], torque["x"], torque["y"], torque["z"]]
    if any(v is None for v in values):
        return None
    return [float(v) for v in values]  # type: ignore[arg-type]


def _episode_recording(
    p: Path, contact: list[tuple[float, list[float] | None]], started_s: float | None
) -> Recording:
    """The contact wrench an episode's detector saw: from the controller's start, finite."""
    start = started_s if started_s is not None else contact[0][0]
    kept = [(t, w) for t, w in contact if t >= start and w is not None]
    if len(kept) < 2:
        raise RecordingError(str(p), f"fewer than two finite {EPISODE_CONTACT_TOPIC} samples")
    t_s = np.array([t for t, _ in kept])
    if np.any(np.diff(t_s) <= 0.0):
        raise RecordingError(str(p), f"{EPISODE_CONTACT_TOPIC}: time does not increase")
    return Recording(
        t_s=t_s,
        wrench_sensor=np.array([w for _, w in kept]),
        labels=np.full(len(kept), UNLABELLED, dtype=np.int64),
        source=f"episode log {EPISODE_CONTACT_TOPIC}",
        frame="sensor",
        name=p.stem,
    )
