"""The episode log's messages as JSON bytes: what :mod:`handover.record.writer` writes.

:func:`encode` writes any message as compact strict JSON: a number that is not finite (a NaN
from a faulty sensor) becomes ``null`` (JSON has no NaN, and Foxglove rejects the
non-standard token), and a value json cannot write itself (an array, an enum, a dataclass)
is turned into one it can, so a log never fails the loop over a type. :func:`hot_messages`
writes the four per-cycle topics from %-templates when every number of the cycle is finite:
faster, and each number reads back as the same double.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from typing import Any

import numpy as np

from handover.record import schemas
from handover.record.cycle import CycleRecord

#: The per-cycle topics, in the order :func:`hot_messages` returns their messages.
HOT_TOPICS = ("/wrench/raw", "/wrench/contact", "/joint_states", "/cycle")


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


def encode(message: Any) -> bytes:
    """``message`` as compact strict JSON (UTF-8), non-finite numbers as ``null``."""
    try:  # fast path: everything finite
        text = json.dumps(message, separators=(",", ":"), allow_nan=False, default=_json_default)
    except ValueError:
        text = json.dumps(
            _finite(message), separators=(",", ":"), allow_nan=False, default=_json_default
        )
    return text.encode()


def changed(new: dict[str, Any], last: dict[str, Any] | None) -> bool:
    """True when ``new`` differs from the ``last`` message written (always for the first)."""
    if last is None:
        return True
    try:
        return bool(new != last)
    except ValueError:  # arrays inside: compare them by value
        return encode(new) != encode(last)


def _vec3(values: list[float]) -> dict[str, float]:
    return {"x": values[0], "y": values[1], "z": values[2]}


def time_ns(t_s: float) -> int:
    """Episode time ``t_s`` [s] as MCAP's log time [ns]; refuses a time not finite and >= 0."""
    if not (math.isfinite(t_s) and t_s >= 0.0):
        raise ValueError(f"t_s = {t_s!r}: episode time must be finite and >= 0")
    return round(t_s * 1e9)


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


def hot_messages(record: CycleRecord, sec: int, nsec: int) -> tuple[bytes, bytes, bytes, bytes]:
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
        encode(
            {
                "timestamp": stamp,
                "frame_id": "sensor",
                "force": _vec3(raw),
                "torque": _vec3(raw[3:]),
            }
        ),
        encode(
            {
                "timestamp": stamp,
                "frame_id": "sensor",
                "force": _vec3(contact),
                "torque": _vec3(contact[3:]),
                "force_base": _vec3(base),
            }
        ),
        encode(
            {
                "timestamp": stamp,
                "name": schemas.JOINT_NAMES,
                "position": q,
                "velocity": dq,
                "position_cmd": q_cmd,
            }
        ),
        encode({"timestamp": stamp, "compute_us": compute_us, "held_mass_kg": mass_kg}),
    )
