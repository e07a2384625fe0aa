"""Reading the episode log back: an MCAP file of :mod:`handover.record.writer` as arrays.

:func:`read_episode` reads a log into an :class:`EpisodeLog` of arrays and lists in the order
they were written, for tests, the timeline plot and replay; a file that is missing or is not
an episode log raises :class:`~handover.errors.EpisodeFileError`.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader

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
    """Read an episode log written by :class:`~handover.record.writer.EpisodeRecorder`.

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
    if metadata.get("episode", {}).get("format") != schemas.FORMAT["format"]:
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
        motion_t_s=np.array([t for t, _ in rows["/detector/motion"]], dtype=float),
        motion=_nan_array(
            [_xyz(m["inertial_force"]) + [m["flange_speed"]] for _, m in rows["/detector/motion"]],
            4,
        ),
    )


def _without_stamp(message: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in message.items() if k != "timestamp"}
