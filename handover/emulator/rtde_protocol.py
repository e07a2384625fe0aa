"""RTDE protocol version 2, as a UR e-Series controller speaks it on port 30004.

Written from Universal Robots' RTDE guide and client library (``rtde/serialize.py``) and from
how ur-rtde 1.6.5 (``src/rtde.cpp``) reads the replies. Every packet is a header ``>HB``
(total size in bytes including the header, command byte) and a payload:

======================  ===  ==============================  ==================================
command                 id   client sends                    controller answers
======================  ===  ==============================  ==================================
request protocol        V    ``>H`` version                  ``>B`` accepted
get controller version  v    nothing                         ``>IIII`` major minor bugfix build
text message            M    ``>B`` len, msg, len, src, lvl  the same (errors, warnings)
setup outputs           O    ``>d`` Hz + comma-separated     ``>B`` recipe id + types
                             names
setup inputs            I    comma-separated names           ``>B`` recipe id + types
start                   S    nothing                         ``>B`` success
pause                   P    nothing                         ``>B`` success
data package            U    ``>B`` recipe id + values       ``>B`` recipe id + values
======================  ===  ==============================  ==================================

A setup answers the type of each name (``VECTOR6D``, ``DOUBLE``, ``INT32``, ``UINT32``,
``UINT64``, ``VECTOR3D``, ``VECTOR6INT32``, ``UINT8``, ``BOOL``), ``NOT_FOUND`` for a name
the controller does not know, and (inputs only) ``IN_USE`` for a register another client
already writes. Values are big-endian.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import cached_property

#: Command bytes.
REQUEST_PROTOCOL_VERSION = ord("V")
GET_URCONTROL_VERSION = ord("v")
TEXT_MESSAGE = ord("M")
DATA_PACKAGE = ord("U")
SETUP_OUTPUTS = ord("O")
SETUP_INPUTS = ord("I")
START = ord("S")
PAUSE = ord("P")
COMMANDS = frozenset(
    {
        REQUEST_PROTOCOL_VERSION,
        GET_URCONTROL_VERSION,
        TEXT_MESSAGE,
        DATA_PACKAGE,
        SETUP_OUTPUTS,
        SETUP_INPUTS,
        START,
        PAUSE,
    }
)

PROTOCOL_VERSION = 2
HEADER = struct.Struct(">HB")
#: The largest packet the emulator accepts [bytes] (a setup naming every variable fits).
MAX_PACKET_BYTES = 16384
#: Text message levels (V2).
EXCEPTION_MESSAGE, ERROR_MESSAGE, WARNING_MESSAGE, INFO_MESSAGE = 0, 1, 2, 3

NOT_FOUND = "NOT_FOUND"
IN_USE = "IN_USE"

#: Struct codes and value counts of the RTDE types.
TYPE_FORMATS: dict[str, str] = {
    "BOOL": "?",
    "UINT8": "B",
    "UINT32": "I",
    "UINT64": "Q",
    "INT32": "i",
    "DOUBLE": "d",
    "VECTOR3D": "3d",
    "VECTOR6D": "6d",
    "VECTOR6INT32": "6i",
    "VECTOR6UINT32": "6I",
}


class ProtocolError(Exception):
    """A packet that breaks the protocol; the message says what was wrong."""


def _registers(prefix: str, count: int, type_name: str, start: int = 0) -> dict[str, str]:
    return {f"{prefix}{i}": type_name for i in range(start, start + count)}


def _io_registers(direction: str) -> dict[str, str]:
    table = {
        f"{direction}_bit_registers0_to_31": "UINT32",
        f"{direction}_bit_registers32_to_63": "UINT32",
    }
    table.update(_registers(f"{direction}_bit_register_", 64, "BOOL", start=64))
    table.update(_registers(f"{direction}_int_register_", 48, "INT32"))
    table.update(_registers(f"{direction}_double_register_", 48, "DOUBLE"))
    return table


#: Every controller-to-client field of PolyScope 5 and its type (the RTDE guide's table).
OUTPUT_TYPES: dict[str, str] = {
    "timestamp": "DOUBLE",
    **{
        name: "VECTOR6D"
        for name in (
            "target_q",
            "target_qd",
            "target_qdd",
            "target_current",
            "target_moment",
            "actual_q",
            "actual_qd",
            "actual_current",
            "actual_current_window",
            "actual_current_as_torque",
            "joint_control_output",
            "actual_TCP_pose",
            "actual_TCP_speed",
            "actual_TCP_force",
            "target_TCP_pose",
            "target_TCP_speed",
            "tcp_offset",
            "actual_TCP_acceleration",
            "target_TCP_acceleration",
            "joint_temperatures",
            "actual_joint_voltage",
            "ft_raw_wrench",
            "wrench_calc_from_currents",
            "payload_inertia",
            "target_base_acceleration",
            "target_base_wrench",
        )
    },
    "actual_digital_input_bits": "UINT64",
    "actual_configurable_digital_input_bits": "UINT64",
    "actual_execution_time": "DOUBLE",
    "target_execution_time": "DOUBLE",
    "robot_mode": "INT32",
    "joint_mode": "VECTOR6INT32",
    "safety_mode": "INT32",
    "safety_status": "INT32",
    "actual_tool_accelerometer": "VECTOR3D",
    "speed_scaling": "DOUBLE",
    "target_speed_fraction": "DOUBLE",
    "actual_momentum": "DOUBLE",
    "actual_main_voltage": "DOUBLE",
    "actual_robot_voltage": "DOUBLE",
    "actual_robot_current": "DOUBLE",
    "actual_digital_output_bits": "UINT64",
    "actual_configurable_digital_output_bits": "UINT64",
    "runtime_state": "UINT32",
    "elbow_position": "VECTOR3D",
    "elbow_velocity": "VECTOR3D",
    "robot_status_bits": "UINT32",
    "safety_status_bits": "UINT32",
    "analog_io_types": "UINT32",
    "standard_analog_input0": "DOUBLE",
    "standard_analog_input1": "DOUBLE",
    "standard_analog_output0": "DOUBLE",
    "standard_analog_output1": "DOUBLE",
    "io_current": "DOUBLE",
    "euromap67_input_bits": "UINT32",
    "euromap67_output_bits": "UINT32",
    "euromap67_24V_voltage": "DOUBLE",
    "euromap67_24V_current": "DOUBLE",
    "tool_mode": "UINT32",
    "tool_analog_input_types": "UINT32",
    "tool_analog_input0": "DOUBLE",
    "tool_analog_input1": "DOUBLE",
    "tool_output_voltage": "INT32",
    "tool_output_current": "DOUBLE",
    "tool_temperature": "DOUBLE",
    "tool_output_mode": "UINT8",
    "tool_digital_output0_mode": "UINT8",
    "tool_digital_output1_mode": "UINT8",
    "tcp_force_scalar": "DOUBLE",
    "joint_position_deviation_ratio": "DOUBLE",
    "collision_detection_ratio": "DOUBLE",
    "payload": "DOUBLE",
    "payload_cog": "VECTOR3D",
    "script_control_line": "UINT32",
    "time_scale_source": "INT32",
    "target_gravity": "VECTOR3D",
    "control_step": "UINT64",
    "actual_robot_energy_consumed": "DOUBLE",
    "actual_robot_braking_energy_dissipated": "DOUBLE",
    "encoder0_raw": "INT32",
    "encoder1_raw": "INT32",
    **_io_registers("output"),
    **_io_registers("input"),  # a client may read the input registers back
}

#: Every client-to-controller field and its type.
INPUT_TYPES: dict[str, str] = {
    "speed_slider_mask": "UINT32",
    "speed_slider_fraction": "DOUBLE",
    "standard_digital_output_mask": "UINT8",
    "standard_digital_output": "UINT8",
    "configurable_digital_output_mask": "UINT8",
    "configurable_digital_output": "UINT8",
    "tool_digital_output_mask": "UINT8",
    "tool_digital_output": "UINT8",
    "standard_analog_output_mask": "UINT8",
    "standard_analog_output_type": "UINT8",
    "standard_analog_output_0": "DOUBLE",
    "standard_analog_output_1": "DOUBLE",
    "external_force_torque": "VECTOR6D",
    **_io_registers("input"),
}


@dataclass(frozen=True)
class Recipe:
    """One setup: its id, the field names and their types, and the payload's struct."""

    recipe_id: int
    names: tuple[str, ...]
    types: tuple[str, ...]

    @cached_property
    def _vectors(self) -> tuple[bool, ...]:
        return tuple(t.startswith("VECTOR") for t in self.types)

    @property
    def valid(self) -> bool:
        return all(t in TYPE_FORMATS for t in self.types)

    @cached_property
    def layout(self) -> struct.Struct:
        """The payload after the recipe id: the values in order, big-endian."""
        return struct.Struct(">" + "".join(TYPE_FORMATS[t] for t in self.types))

    def pack(self, values: Sequence[object]) -> bytes:
        """A data package (header included) with one value or vector per field."""
        flat: list[object] = []
        for value, vector in zip(values, self._vectors, strict=True):
            if vector:
                flat.extend(value)  # type: ignore[arg-type, call-overload]
            else:
                flat.append(value)
        return packet(DATA_PACKAGE, bytes([self.recipe_id]) + self.layout.pack(*flat))

    def unpack(self, body: bytes) -> dict[str, object]:
        """Field name -> value (vectors as tuples) from a data package body after the id."""
        layout = self.layout
        if len(body) != layout.size:
            raise ProtocolError(
                f"data package for recipe {self.recipe_id}: {len(body)} bytes of values, "
                f"the recipe's types take {layout.size}"
            )
        flat = layout.unpack(body)
        out: dict[str, object] = {}
        i = 0
        for name, type_name in zip(self.names, self.types, strict=True):
            n = 6 if type_name.startswith("VECTOR6") else 3 if type_name == "VECTOR3D" else 1
            out[name] = flat[i] if n == 1 else tuple(flat[i : i + n])
            i += n
        return out


def packet(command: int, payload: bytes = b"") -> bytes:
    """One packet: header (size, command) and payload."""
    size = HEADER.size + len(payload)
    if size > 0xFFFF:
        raise ProtocolError(f"a packet of {size} bytes does not fit the 16-bit size")
    return HEADER.pack(size, command) + payload


def bool_reply(command: int, ok: bool) -> bytes:
    return packet(command, b"\x01" if ok else b"\x00")


def controller_version_reply(version: tuple[int, int, int, int]) -> bytes:
    return packet(GET_URCONTROL_VERSION, struct.pack(">IIII", *version))


def text_message(message: str, source: str, level: int) -> bytes:
    """A V2 text message (each string cut to 255 bytes)."""
    msg = message.encode("utf-8", errors="replace")[:255]
    src = source.encode("utf-8", errors="replace")[:255]
    return packet(TEXT_MESSAGE, bytes([len(msg)]) + msg + bytes([len(src)]) + src + bytes([level]))


def setup_reply(command: int, recipe_id: int, types: Sequence[str]) -> bytes:
    return packet(command, bytes([recipe_id]) + ",".join(types).encode("ascii"))


def parse_names(payload: bytes) -> tuple[str, ...]:
    """Comma-separated field names (ur-rtde ends the list with a comma)."""
    try:
        text = payload.decode("ascii")
    except UnicodeDecodeError as exc:
        raise ProtocolError(f"field names are not ASCII: {exc}") from None
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise ProtocolError("a setup without any field name")
    return names


class PacketReader:
    """Cuts a byte stream into packets; a size below the header or above
    :data:`MAX_PACKET_BYTES` is a :class:`ProtocolError` (the stream is lost after it)."""

    def __init__(self) -> None:
        self._buffer = bytearray()

    def feed(self, data: bytes) -> Iterator[tuple[int, bytes]]:
        """The (command, payload) of every complete packet received so far."""
        self._buffer += data
        while len(self._buffer) >= HEADER.size:
            size, command = HEADER.unpack_from(self._buffer)
            if size < HEADER.size or size > MAX_PACKET_BYTES:
                raise ProtocolError(
                    f"packet size {size} (command {command}) outside "
                    f"[{HEADER.size}, {MAX_PACKET_BYTES}]: the stream cannot be resynchronised"
                )
            if len(self._buffer) < size:
                return
            payload = bytes(self._buffer[HEADER.size : size])
            del self._buffer[:size]
            yield command, payload
