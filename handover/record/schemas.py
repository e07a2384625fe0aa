"""The episode log's topics and their JSON schemas (what Foxglove shows for each topic).

Every message is a JSON object with a ``timestamp`` ``{sec, nsec}`` (the episode time, as
Foxglove's ``time`` type), and is logged with ``log_time`` = ``publish_time`` = that time in
nanoseconds. Vectors use the field layout of Foxglove's well-known ``foxglove.Vector3``
(``{x, y, z}``); the controller's notes go to ``/log`` as Foxglove's well-known
``foxglove.Log``, which its Log panel reads. Foxglove has no wrench or joint-state schema,
so those are this project's (``handover.*``), built from the same parts.

Numbers that are not finite (a NaN from a faulty sensor) are written as JSON ``null``:
JSON has no NaN, and Foxglove rejects the non-standard ``NaN`` token.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from perception.gestures import LABELS

#: Written as the ``episode`` metadata record of every log; a reader checks it.
FORMAT = {"format": "haptic-handover/episode", "version": 1}

JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

_TIME: dict[str, Any] = {
    "type": "object",
    "title": "time",
    "description": "Episode time (seconds since the episode start)",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
}

_NUMBER: dict[str, Any] = {"type": ["number", "null"]}


def _vector3(description: str) -> dict[str, Any]:
    return {
        "title": "foxglove.Vector3",
        "description": description,
        "type": "object",
        "properties": {"x": _NUMBER, "y": _NUMBER, "z": _NUMBER},
    }


def _array6(description: str) -> dict[str, Any]:
    return {
        "type": "array",
        "items": _NUMBER,
        "minItems": 6,
        "maxItems": 6,
        "description": description,
    }


def _object(
    title: str, description: str, properties: dict[str, Any], *, open_: bool = False
) -> dict[str, Any]:
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": {"timestamp": _TIME, **properties},
        "required": ["timestamp", *properties],
        "additionalProperties": open_,
    }


@dataclass(frozen=True, slots=True)
class Topic:
    """A fixed topic: its name, the schema's name and JSON schema, and when it is written."""

    name: str
    schema_name: str
    schema: dict[str, Any]
    written: str

    def schema_bytes(self) -> bytes:
        return json.dumps(self.schema, separators=(",", ":")).encode()


_WRENCH = {
    "frame_id": {"type": "string", "description": "Frame the wrench is expressed in"},
    "force": _vector3("Force [N]"),
    "torque": _vector3("Torque [N m]"),
}

WRENCH_RAW = Topic(
    "/wrench/raw",
    "handover.Wrench",
    _object("handover.Wrench", "Raw wrist force-torque reading, bias included", _WRENCH),
    "every cycle (500 Hz)",
)
WRENCH_CONTACT = Topic(
    "/wrench/contact",
    "handover.ContactWrench",
    _object(
        "handover.ContactWrench",
        "Contact wrench: raw minus bias, payload gravity and inertia (sensor frame)",
        {**_WRENCH, "force_base": _vector3("The contact force in the base frame [N]")},
    ),
    "every cycle (500 Hz)",
)
JOINT_STATES = Topic(
    "/joint_states",
    "handover.JointState",
    _object(
        "handover.JointState",
        "Measured and commanded joint positions of the UR5e",
        {
            "name": {"type": "array", "items": {"type": "string"}},
            "position": _array6("Measured joint positions [rad]"),
            "velocity": _array6("Measured joint velocities [rad/s]"),
            "position_cmd": _array6("Commanded joint positions (servo target) [rad]"),
        },
    ),
    "every cycle (500 Hz)",
)
CYCLE = Topic(
    "/cycle",
    "handover.Cycle",
    _object(
        "handover.Cycle",
        "The controller's own figures for one cycle",
        {
            "compute_us": {
                "type": "number",
                "description": "Controller compute [us], simulator excluded",
            },
            "held_mass_kg": {"type": "number", "description": "Estimated mass held [kg]"},
        },
    ),
    "every cycle (500 Hz)",
)
GRIPPER = Topic(
    "/gripper",
    "handover.Gripper",
    _object(
        "handover.Gripper",
        "Gripper state, opening and command",
        {
            "state": {"type": "string", "enum": ["open", "closing", "closed", "opening"]},
            "opening": {"type": "number", "description": "0 closed .. 1 open"},
            "cmd_closed": {"type": "boolean", "description": "The controller commands it closed"},
        },
    ),
    "on change of state, opening or command",
)
PROBABILITIES = Topic(
    "/gesture/probabilities",
    "handover.GestureProbabilities",
    _object(
        "handover.GestureProbabilities",
        "The detector's class probabilities over its window",
        {label: {"type": "number", "minimum": 0, "maximum": 1} for label in LABELS},
    ),
    "on every detector hop",
)
EVENTS = Topic(
    "/gesture/events",
    "handover.GestureEvent",
    _object(
        "handover.GestureEvent",
        "A detected gesture onset or offset",
        {
            "event_t_s": {"type": "number", "description": "When the gesture started/ended [s]"},
            "kind": {"type": "string", "enum": ["onset", "offset"]},
            "gesture": {"type": "string", "enum": list(LABELS)},
            "confidence": {"type": "number"},
            "revision": {"type": "boolean"},
        },
    ),
    "once per event, at the cycle that emitted it",
)
MOTION = Topic(
    "/detector/motion",
    "handover.MotionState",
    _object(
        "handover.MotionState",
        "The motion state the detector received with the contact wrench",
        {
            "inertial_force": _vector3(
                "Inertial force the compensation subtracted beyond the load's weight [N], "
                "sensor frame"
            ),
            "flange_speed": {"type": "number", "description": "Flange linear speed [m/s]"},
        },
    ),
    "every cycle the detector reads the contact wrench (500 Hz)",
)
CHART_STATE = Topic(
    "/chart/state",
    "handover.ChartState",
    _object(
        "handover.ChartState", "The handover state chart's state", {"state": {"type": "string"}}
    ),
    "when the state changes (and the first cycle)",
)
RELEASE_GATE = Topic(
    "/release_gate",
    "handover.ReleaseGate",
    _object("handover.ReleaseGate", "The release gate's inputs and verdict", {}, open_=True),
    "every cycle while the gate is engaged",
)
TRUTH = Topic(
    "/truth",
    "handover.Truth",
    _object(
        "handover.Truth", "Simulation ground truth: the person's actions and grip", {}, open_=True
    ),
    "simulation only, when it changes",
)
LOG = Topic(
    "/log",
    "foxglove.Log",
    {
        "title": "foxglove.Log",
        "description": "A log message",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "level": {"type": "integer", "minimum": 0, "maximum": 5},
            "message": {"type": "string"},
            "name": {"type": "string"},
            "file": {"type": "string"},
            "line": {"type": "integer", "minimum": 0},
        },
        "required": ["timestamp", "level", "message", "name", "file", "line"],
    },
    "one message per controller note",
)

#: Every topic, in the order the recorder registers them.
TOPICS: tuple[Topic, ...] = (
    WRENCH_RAW,
    WRENCH_CONTACT,
    JOINT_STATES,
    CYCLE,
    GRIPPER,
    PROBABILITIES,
    EVENTS,
    MOTION,
    CHART_STATE,
    RELEASE_GATE,
    TRUTH,
    LOG,
)

#: foxglove.Log's level for an informational message.
LOG_LEVEL_INFO = 2
