"""The emulated UR e-Series controller's state, advanced one 2 ms tick at a time.

:class:`EmulatedController` holds what the network interfaces read and write: robot mode,
safety mode, runtime state and their status bits, the RTDE input and output registers, the
standard, configurable and tool digital outputs, the payload and TCP set on the controller,
the wrist sensor's zero, the running program (ur-rtde's control script as a
:class:`~handover.emulator.mailbox.Mailbox`) and the arm (:class:`EmulatedWorld`, driven
through :class:`~handover.emulator.servo.JointMotion`). All access holds :attr:`lock`; the
tick thread calls :meth:`tick`, the network sessions the rest.

Safety as a real controller does it: a servo target the arm cannot follow, or
``triggerProtectiveStop``, is a protective stop (safety mode PROTECTIVE_STOP, the program
stops, the arm decelerates and holds; ``unlock protective stop`` on the dashboard, 5 s after
it, clears it). A program starts only with the robot RUNNING (powered, brakes released) and
the safety mode NORMAL.

Modelled values: timestamp, joints (actual and target), TCP pose and speed (forward
kinematics of the project's UR5e model), ``ft_raw_wrench`` (the simulated sensor, its frame),
``actual_TCP_force`` (the raw reading minus the zero taken by ``zeroFtSensor`` minus the
wrench that holds the payload set on the controller: what the flange applies beyond the
payload's weight, rotated into the base frame, about the TCP; the real controller's sign
convention is one of the things only a robot shows),
payload, modes and status bits, registers, digital outputs. Every other field has its RTDE
type and a constant, plausible value (temperatures, voltages, currents).
"""

from __future__ import annotations

import collections
import math
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from handover.emulator.arm_bridge import EmulatedWorld
from handover.emulator.mailbox import Mailbox, is_control_script
from handover.emulator.servo import JointMotion
from handover.emulator.truth_log import TruthLog
from handover.world.scenario import Scenario
from robot.model import GRAVITY_M_S2, ROBOTIQ_2F85
from robot.ur_modes import (
    ROBOT_IDLE,
    ROBOT_MODES,
    ROBOT_POWER_OFF,
    ROBOT_POWER_ON,
    ROBOT_RUNNING,
    RUNTIME_PAUSED,
    RUNTIME_PLAYING,
    RUNTIME_STOPPED,
    SAFETY_MODES,
    SAFETY_NORMAL,
    SAFETY_PROTECTIVE_STOP,
    SAFETY_REDUCED,
)

# The controller's modes under the emulator's short names (robot.ur_modes has the tables).
POWER_OFF, POWER_ON, IDLE, RUNNING = ROBOT_POWER_OFF, ROBOT_POWER_ON, ROBOT_IDLE, ROBOT_RUNNING
NORMAL, REDUCED, PROTECTIVE_STOP = SAFETY_NORMAL, SAFETY_REDUCED, SAFETY_PROTECTIVE_STOP
STOPPED, PLAYING, PAUSED = RUNTIME_STOPPED, RUNTIME_PLAYING, RUNTIME_PAUSED
ROBOT_MODE_NAMES, SAFETY_MODE_NAMES = ROBOT_MODES, SAFETY_MODES
#: Joint modes (``joint_mode``): running, power off, idle (brakes on).
_JOINT_RUNNING, _JOINT_POWER_OFF, _JOINT_IDLE = 253, 239, 255
#: A protective stop can be unlocked this long after it happened [s].
UNLOCK_DELAY_S = 5.0
#: Deceleration of the servo target on a protective stop or a program stop [rad/s^2].
STOP_DECELERATION_RAD_S2 = 10.0
#: Ticks of raw readings ``zeroFtSensor`` averages (50 ms).
ZERO_TICKS = 25
#: World ticks between two ``sample`` lines of the truth log (0.1 s).
SAMPLE_TICKS = 50

_REGISTER = re.compile(r"^(input|output)_(int|double|bit)_register_(\d+)$")
_BIT_BLOCK = re.compile(r"^(input|output)_bit_registers(0_to_31|32_to_63)$")


@dataclass(frozen=True)
class Identity:
    """What the controller says it is (dashboard and RTDE)."""

    controller_version: tuple[int, int, int, int] = (5, 21, 0, 0)
    serial_number: str = "20235500042"
    robot_model: str = "UR5"

    @property
    def polyscope_version(self) -> str:
        return ".".join(str(v) for v in self.controller_version)


@dataclass(frozen=True)
class Injection:
    """A scheduled event: ``kind`` at ``delay_s`` after ``anchor``.

    kinds: ``protective_stop``, ``program_stop`` (as the pendant's stop button),
    ``network_loss`` (every connection dropped and refused, as a pulled cable); anchors:
    ``load`` (the scenario loaded), ``grasp`` (the object held), ``transport``, ``present``.
    """

    kind: str
    anchor: str
    delay_s: float

    KINDS = ("protective_stop", "program_stop", "network_loss")
    ANCHORS = ("load", "grasp", "transport", "present")

    @classmethod
    def parse(cls, text: str) -> Injection:
        """``KIND@ANCHOR+SECONDS`` (``protective_stop@grasp+0.5``); ValueError if malformed."""
        match = re.fullmatch(r"(\w+)@(\w+)(?:\+([0-9.]+))?", text.strip())
        if not match or match.group(1) not in cls.KINDS or match.group(2) not in cls.ANCHORS:
            raise ValueError(
                f"{text!r}: expected KIND@ANCHOR+SECONDS with KIND one of "
                f"{', '.join(cls.KINDS)} and ANCHOR one of {', '.join(cls.ANCHORS)}"
            )
        return cls(match.group(1), match.group(2), float(match.group(3) or 0.0))


def _axis_angle(rotation: np.ndarray) -> list[float]:
    return list(pin.log3(rotation).tolist())


def _cross(a: list[float], b: list[float]) -> list[float]:
    """a x b of two 3-lists (plain floats: numpy's cross costs ~20 us a call)."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


class EmulatedController:
    """The controller's state machine and registers around one :class:`EmulatedWorld`."""

    def __init__(
        self,
        scenario: Scenario,
        log: TruthLog,
        identity: Identity | None = None,
        *,
        powered: bool = True,
        remote_control: bool = True,
        injections: tuple[Injection, ...] = (),
        tool_gripper_pin: int | None = 0,
        tool_gripper_closed_level: bool = True,
    ) -> None:
        self.lock = threading.RLock()
        self.identity = identity or Identity()
        self.log = log
        self.period_s = 0.002
        self.ticks = 0
        self.robot_mode = RUNNING if powered else POWER_OFF
        self.safety_mode = NORMAL
        self.remote_control = remote_control
        self.program: Mailbox | None = None
        self.playing_loaded = False  # "play" started the loaded program (does nothing)
        self.paused = False
        self.in_int = [0] * 48
        self.in_double = [0.0] * 48
        self.in_bits = [False] * 128
        self.out_int = [0] * 48
        self.out_double = [0.0] * 48
        self.out_bits = [False] * 128
        self.standard_do = 0
        self.configurable_do = 0
        self.tool_do = 0
        self.speed_slider = 1.0
        self.analog_out = [0.0, 0.0]
        self.external_wrench = [0.0] * 6
        self.payload_kg = ROBOTIQ_2F85.mass_kg
        self.payload_cog_m: tuple[float, float, float] = ROBOTIQ_2F85.com_m
        self.payload_inertia = list(ROBOTIQ_2F85.inertia_kgm2)
        self.tcp_offset = [0.0] * 6
        self.ft_zero = np.zeros(6)
        self.tool_gripper_pin = tool_gripper_pin
        self.tool_gripper_closed_level = tool_gripper_closed_level
        self.injections = list(injections)
        self.errors: list[str] = []  # problems reported to clients' users (also logged)
        self.protective_stop_reason: str | None = None
        self._protective_stop_t = -math.inf
        self.on_network_loss: Callable[[], None] | None = None
        self.tick_cpu_ms = 0.0
        self._getters = self._make_getters()
        self._cache: dict[str, Any] = {}
        self._kinematics: dict[str, Any] = {}
        self._recent_raw: collections.deque[np.ndarray] = collections.deque(maxlen=ZERO_TICKS)
        self.world: EmulatedWorld
        self.motion: JointMotion
        self._grasp_t: float | None = None
        self.load_scenario(scenario)

    # --- scenario ----------------------------------------------------------------------

    def load_scenario(self, scenario: Scenario) -> None:
        """Reset the world to ``scenario``: the arm at home, the object in the open gripper."""
        with self.lock:
            self.world = EmulatedWorld(scenario, self._world_event)
            self.motion = JointMotion(self.world.q_home_rad, self.period_s)
            self._kinematics = {
                "actual": self.world.model.model.createData(),
                "target": self.world.model.model.createData(),
            }
            self.ft_zero = np.zeros(6)
            self._recent_raw.clear()
            self._grasp_t = None
            self._fired: set[int] = set()
            self._cache = {}
            self.report("world_loaded", scenario=scenario.name, seed=scenario.seed)

    @property
    def scenario(self) -> Scenario:
        return self.world.scenario

    # --- the tick ------------------------------------------------------------------------

    @property
    def timestamp_s(self) -> float:
        """Controller time [s]: ticks since the emulator started."""
        return self.ticks * self.period_s

    def tick(self) -> None:
        """One 2 ms controller cycle: the program, the motion, one step of the world."""
        c0 = time.thread_time()
        with self.lock:
            self.ticks += 1
            self._cache = {}
            self._run_injections()
            program = self.program
            if program is not None and not self.paused:
                program.step()
                if self.program is program and not program.running:
                    self._program_ended(program.error or "the script ended")
            target = self.motion.step()
            self.world.step(target)
            self._recent_raw.append(np.asarray(self.world.state().wrench_sensor, dtype=float))
            if self._grasp_t is None and self.world.sim.truth.object_attached:
                self._grasp_t = self.world.t_s
            if self.ticks % SAMPLE_TICKS == 0:
                self._sample()
        self.tick_cpu_ms = (time.thread_time() - c0) * 1e3

    def _program_ended(self, why: str) -> None:
        self.program = None
        self.report("script_stopped", reason=why)
        if self.motion.mode != "hold":
            self.motion.stop(STOP_DECELERATION_RAD_S2)

    def _run_injections(self) -> None:
        anchors = {
            "load": 0.0,
            "grasp": self._grasp_t,
            "transport": self.world.phase_start_s.get("transport"),
            "present": self.world.phase_start_s.get("present"),
        }
        for i, injection in enumerate(self.injections):
            start = anchors[injection.anchor]
            if i in self._fired or start is None or self.world.t_s < start + injection.delay_s:
                continue
            self._fired.add(i)
            self.report("injected", kind=injection.kind, anchor=injection.anchor)
            if injection.kind == "protective_stop":
                self.protective_stop(f"injected at {injection.anchor}+{injection.delay_s} s")
            elif injection.kind == "program_stop":
                self.stop_program("the program was stopped (injected)")
            elif injection.kind == "network_loss" and self.on_network_loss is not None:
                self.on_network_loss()

    def _sample(self) -> None:
        state = self.world.state()
        truth = self.world.sim.truth
        self.report(
            "sample",
            q=state.q_rad,
            contact_wrench_sensor=truth.contact_wrench_sensor,
            gripper_opening=state.gripper_opening,
            object_attached=truth.object_attached,
        )

    # --- events --------------------------------------------------------------------------

    def _world_event(self, event: str, fields: dict[str, Any]) -> None:
        self.log.write(event, {"timestamp": self.timestamp_s, **fields})

    def report(self, event: str, **fields: object) -> None:
        """An event for the truth log, at the current world and controller time."""
        world = getattr(self, "world", None)
        t = world.t_s if world is not None else 0.0
        self.log.write(event, {"t": t, "timestamp": self.timestamp_s, **fields})
        if event in ("script_error", "protocol_error", "program_not_run"):
            self.errors.append(str(fields.get("message")))

    # --- programs ------------------------------------------------------------------------

    def start_program(self, text: str, port: int) -> str | None:
        """A program received on the script port; None when it runs, else why not."""
        with self.lock:
            first = text.strip().splitlines()[0] if text.strip() else ""
            if text.lstrip().startswith("sec "):
                why = f"secondary program {first!r} on port {port}: not emulated (ignored)"
                self.report("program_not_run", message=why)
                return why
            if self.robot_mode != RUNNING or self.safety_mode != NORMAL:
                why = (
                    f"program not started: robot mode {ROBOT_MODE_NAMES[self.robot_mode]}, "
                    f"safety mode {SAFETY_MODE_NAMES.get(self.safety_mode)}"
                )
                self.report("program_not_run", message=why)
                return why
            if self.program is not None:
                self.program.stop()
                self._program_ended("replaced by a new program")
            self.playing_loaded = False
            self.paused = False
            if not is_control_script(text):
                why = (
                    f"program {first!r} is not ur-rtde's control script: the emulator runs "
                    "only that one"
                )
                self.report("program_not_run", message=why)
                return why
            self.program = Mailbox(self, text)
            self.report(
                "script_started",
                port=port,
                int_offset=self.program.int_offset,
                float_offset=self.program.float_offset,
            )
            return None

    def stop_program(self, why: str = "stopped from the dashboard") -> bool:
        """Stop whatever runs; False if nothing did."""
        with self.lock:
            was = self.program is not None or self.playing_loaded
            if self.program is not None:
                self.program.stop()
                self._program_ended(why)
            self.playing_loaded = False
            self.paused = False
            return was

    @property
    def runtime_state(self) -> int:
        if self.program is None and not self.playing_loaded:
            return STOPPED
        return PAUSED if self.paused else PLAYING

    # --- safety and power --------------------------------------------------------------

    def protective_stop(self, reason: str) -> None:
        """Protective stop: the program stops, the arm decelerates and holds."""
        with self.lock:
            if self.safety_mode == PROTECTIVE_STOP:
                return
            self.safety_mode = PROTECTIVE_STOP
            self.protective_stop_reason = reason
            self._protective_stop_t = self.timestamp_s
            self.report("protective_stop", reason=reason)
            self.stop_program(f"protective stop: {reason}")
            self.motion.stop(STOP_DECELERATION_RAD_S2)

    def unlock_protective_stop(self) -> str:
        """The dashboard's answer to ``unlock protective stop``."""
        with self.lock:
            if self.safety_mode == PROTECTIVE_STOP:
                if self.timestamp_s - self._protective_stop_t < UNLOCK_DELAY_S:
                    return (
                        "Cannot unlock protective stop until 5s after occurrence. "
                        "Always inspect cause of protective stop before unlocking"
                    )
                self.safety_mode = NORMAL
                self.protective_stop_reason = None
                self.report("protective_stop_unlocked")
            return "Protective stop releasing"

    def power_on(self) -> None:
        with self.lock:
            if self.robot_mode == POWER_OFF:
                self.robot_mode = IDLE
                self.report("robot_mode", mode="IDLE")

    def brake_release(self) -> None:
        with self.lock:
            if self.robot_mode in (POWER_ON, IDLE):
                self.robot_mode = RUNNING
                self.report("robot_mode", mode="RUNNING")

    def power_off(self) -> None:
        with self.lock:
            self.stop_program("power off")
            self.robot_mode = POWER_OFF
            self.motion.hold_here(self.world.state().q_rad)
            self.report("robot_mode", mode="POWER_OFF")

    # --- what the mailbox does ---------------------------------------------------------

    def read_input_int(self, index: int) -> int:
        return self.in_int[index]

    def read_input_float(self, index: int) -> float:
        return self.in_double[index]

    def write_output_int(self, index: int, value: int) -> None:
        self.out_int[index] = int(value)

    def zero_ft_sensor(self) -> None:
        """Zero ``actual_TCP_force`` at the reading of the last :data:`ZERO_TICKS` ticks
        (their mean: one sample's noise would stay in the zero); ``ft_raw_wrench`` stays raw."""
        raw = np.mean(self._recent_raw, axis=0) if self._recent_raw else np.zeros(6)
        self.ft_zero = raw - self._payload_wrench_sensor()
        self.report("ft_sensor_zeroed", raw=raw)

    def set_payload(self, mass_kg: float, cog_m: tuple[float, float, float] | None) -> None:
        self.payload_kg = float(mass_kg)
        if cog_m is not None:
            self.payload_cog_m = (float(cog_m[0]), float(cog_m[1]), float(cog_m[2]))
        self.report("payload_set", mass_kg=self.payload_kg, cog_m=list(self.payload_cog_m))

    def set_tcp(self, pose: tuple[float, ...]) -> None:
        self.tcp_offset = [float(v) for v in pose]
        self.report("tcp_set", pose=self.tcp_offset)

    # --- RTDE inputs ---------------------------------------------------------------------

    def write_inputs(self, values: dict[str, object]) -> None:
        """Apply one input data package (field name -> value)."""
        with self.lock:
            for name, value in values.items():
                match = _REGISTER.match(name)
                if match:
                    index = int(match.group(3))
                    kind = match.group(2)
                    if kind == "int":
                        self.in_int[index] = int(value)  # type: ignore[call-overload]
                    elif kind == "double":
                        self.in_double[index] = float(value)  # type: ignore[arg-type]
                    else:
                        self.in_bits[index] = bool(value)
                    continue
                block = _BIT_BLOCK.match(name)
                if block:
                    base = 0 if block.group(2) == "0_to_31" else 32
                    bits = int(value)  # type: ignore[call-overload]
                    for i in range(32):
                        self.in_bits[base + i] = bool(bits >> i & 1)
                elif name == "speed_slider_fraction" and values.get("speed_slider_mask"):
                    self.speed_slider = min(1.0, max(0.0, float(value)))  # type: ignore[arg-type]
                elif name == "standard_analog_output_0":
                    self.analog_out[0] = float(value)  # type: ignore[arg-type]
                elif name == "standard_analog_output_1":
                    self.analog_out[1] = float(value)  # type: ignore[arg-type]
                elif name == "external_force_torque":
                    self.external_wrench = [float(v) for v in value]  # type: ignore[attr-defined]
            for prefix, attr in (
                ("standard", "standard_do"),
                ("configurable", "configurable_do"),
                ("tool", "tool_do"),
            ):
                mask = values.get(f"{prefix}_digital_output_mask")
                level = values.get(f"{prefix}_digital_output")
                if mask is not None and level is not None:
                    old = getattr(self, attr)
                    new = (old & ~int(mask)) | (int(level) & int(mask))  # type: ignore[call-overload]
                    setattr(self, attr, new)
                    if prefix == "tool" and new != old:
                        self._tool_output_changed(old, new)

    def _tool_output_changed(self, old: int, new: int) -> None:
        self.report("tool_digital_output", bits=new)
        pin_index = self.tool_gripper_pin
        if pin_index is None or (old ^ new) >> pin_index & 1 == 0:
            return
        level = bool(new >> pin_index & 1)
        self.world.command_gripper(level == self.tool_gripper_closed_level)

    # --- RTDE outputs --------------------------------------------------------------------

    def getter(self, name: str) -> Callable[[], object] | None:
        """A function returning ``name``'s current value, or None for an unknown name."""
        match = _REGISTER.match(name)
        if match:
            direction, kind, index = match.group(1), match.group(2), int(match.group(3))
            tables: dict[tuple[str, str], list[Any]] = {
                ("input", "int"): self.in_int,
                ("input", "double"): self.in_double,
                ("input", "bit"): self.in_bits,
                ("output", "int"): self.out_int,
                ("output", "double"): self.out_double,
                ("output", "bit"): self.out_bits,
            }
            table = tables[(direction, kind)]
            if index >= len(table) or (kind == "bit" and index < 64):
                return None
            return lambda: table[index]
        block = _BIT_BLOCK.match(name)
        if block:
            bits = self.in_bits if block.group(1) == "input" else self.out_bits
            base = 0 if block.group(2) == "0_to_31" else 32
            return lambda: sum(1 << i for i in range(32) if bits[base + i])
        return self._getters.get(name)

    def _state(self) -> Any:
        if "state" not in self._cache:
            self._cache["state"] = self.world.state()
        return self._cache["state"]

    def _tcp(self, which: str) -> tuple[list[float], list[float], np.ndarray]:
        """TCP pose [x, y, z, rx, ry, rz] and speed [m/s, rad/s] in the base frame, and the
        flange's rotation (3, 3), for the ``actual`` or the ``target`` joints (once a tick)."""
        key = f"tcp_{which}"
        cached = self._cache.get(key)
        if cached is not None:
            result: tuple[list[float], list[float], np.ndarray] = cached
            return result
        if which == "actual":
            state = self._state()
            q, dq = state.q_rad, state.dq_rad_s
        else:
            q, dq = self.motion.target_rad, self.motion.velocity_rad_s
        model = self.world.model
        data = self._kinematics[which]
        pin.forwardKinematics(model.model, data, q, dq)
        flange = pin.updateFramePlacement(model.model, data, model.flange_frame_id)
        rotation = np.array(flange.rotation)
        velocity = pin.getFrameVelocity(
            model.model, data, model.flange_frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        linear = velocity.linear.tolist()
        angular = velocity.angular.tolist()
        if any(self.tcp_offset):
            offset = pin.SE3(pin.exp3(np.array(self.tcp_offset[3:])), np.array(self.tcp_offset[:3]))
            tcp = flange * offset
            position = tcp.translation.tolist()
            tcp_rotation = tcp.rotation
            lever = [a - b for a, b in zip(position, flange.translation.tolist(), strict=True)]
            linear = [a + b for a, b in zip(linear, _cross(angular, lever), strict=True)]
        else:
            position = flange.translation.tolist()
            tcp_rotation = rotation
        pose = [*position, *_axis_angle(tcp_rotation)]
        result = (pose, [*linear, *angular], rotation)
        self._cache[key] = result
        return result

    def _payload_wrench_sensor(self) -> np.ndarray:
        """The wrench the payload set on the controller loads the sensor with (sensor frame)."""
        rotation = self._tcp("actual")[2]
        force = (rotation[2] * (self.payload_kg * GRAVITY_M_S2)).tolist()  # R^T [0, 0, m g]
        return np.array([*force, *_cross(list(self.payload_cog_m), force)])

    def _tcp_force(self) -> list[float]:
        """``actual_TCP_force``: zeroed, payload-compensated, base frame, about the TCP."""
        cached = self._cache.get("tcp_force")
        if cached is not None:
            return list(cached)
        raw = np.asarray(self._state().wrench_sensor, dtype=float)
        wrench = (raw - self.ft_zero - self._payload_wrench_sensor()).tolist()
        rotation = self._tcp("actual")[2]
        torque_tcp = [
            a - b for a, b in zip(wrench[3:], _cross(self.tcp_offset[:3], wrench[:3]), strict=True)
        ]
        out = [*(rotation @ wrench[:3]).tolist(), *(rotation @ torque_tcp).tolist()]
        self._cache["tcp_force"] = out
        return out

    def _status_bits(self) -> int:
        powered = self.robot_mode in (POWER_ON, IDLE, RUNNING)
        return int(powered) | (int(self.runtime_state == PLAYING) << 1)

    def _safety_bits(self) -> int:
        if self.safety_mode == NORMAL:
            return 1
        if self.safety_mode == PROTECTIVE_STOP:
            return (1 << 2) | (1 << 10)
        return 1 << 10

    def _joint_mode(self) -> list[int]:
        mode = {RUNNING: _JOINT_RUNNING, POWER_OFF: _JOINT_POWER_OFF}.get(
            self.robot_mode, _JOINT_IDLE
        )
        return [mode] * 6

    def _make_getters(self) -> dict[str, Callable[[], object]]:
        zeros6 = [0.0] * 6
        zeros3 = [0.0] * 3

        def constant(value: object) -> Callable[[], object]:
            return lambda: value

        getters: dict[str, Callable[[], object]] = {
            "timestamp": lambda: self.timestamp_s,
            "target_q": lambda: self.motion.target_rad.tolist(),
            "target_qd": lambda: self.motion.velocity_rad_s.tolist(),
            "actual_q": lambda: self._state().q_rad.tolist(),
            "actual_qd": lambda: self._state().dq_rad_s.tolist(),
            "actual_TCP_pose": lambda: self._tcp("actual")[0],
            "actual_TCP_speed": lambda: self._tcp("actual")[1],
            "target_TCP_pose": lambda: self._tcp("target")[0],
            "target_TCP_speed": lambda: self._tcp("target")[1],
            "actual_TCP_force": self._tcp_force,
            "tcp_force_scalar": lambda: float(np.linalg.norm(self._tcp_force()[:3])),
            "ft_raw_wrench": lambda: np.asarray(self._state().wrench_sensor).tolist(),
            "tcp_offset": lambda: list(self.tcp_offset),
            "robot_mode": lambda: self.robot_mode,
            "safety_mode": lambda: self.safety_mode,
            "safety_status": lambda: self.safety_mode,
            "runtime_state": lambda: self.runtime_state,
            "robot_status_bits": self._status_bits,
            "safety_status_bits": self._safety_bits,
            "joint_mode": self._joint_mode,
            "payload": lambda: self.payload_kg,
            "payload_cog": lambda: list(self.payload_cog_m),
            "payload_inertia": lambda: list(self.payload_inertia),
            "speed_scaling": lambda: 1.0 if self.runtime_state == PLAYING else 0.0,
            "target_speed_fraction": lambda: self.speed_slider,
            "actual_digital_output_bits": lambda: (
                self.standard_do | self.configurable_do << 8 | self.tool_do << 16
            ),
            "actual_configurable_digital_output_bits": lambda: self.configurable_do,
            "standard_analog_output0": lambda: self.analog_out[0],
            "standard_analog_output1": lambda: self.analog_out[1],
            "actual_execution_time": lambda: self.tick_cpu_ms,
            "control_step": lambda: self.ticks,
            "actual_tool_accelerometer": lambda: (
                self._tcp("actual")[2].T @ np.array([0.0, 0.0, GRAVITY_M_S2])
            ).tolist(),
            "elbow_position": self._elbow,
            "target_gravity": constant([0.0, 0.0, GRAVITY_M_S2]),
            "joint_temperatures": constant([30.0] * 6),
            "tool_temperature": constant(32.0),
            "actual_main_voltage": constant(48.0),
            "actual_robot_voltage": constant(48.0),
            "actual_robot_current": constant(1.0),
            "actual_joint_voltage": constant([48.0] * 6),
            "tool_output_voltage": constant(24),
            "tool_output_current": constant(0.05),
            "io_current": constant(0.1),
            "target_execution_time": constant(2.0),
        }
        for name in (
            "target_qdd",
            "target_current",
            "target_moment",
            "actual_current",
            "actual_current_window",
            "actual_current_as_torque",
            "joint_control_output",
            "actual_TCP_acceleration",
            "target_TCP_acceleration",
            "wrench_calc_from_currents",
            "target_base_acceleration",
            "target_base_wrench",
        ):
            getters[name] = constant(zeros6)
        for name in ("elbow_velocity",):
            getters[name] = constant(zeros3)
        for name in (
            "actual_digital_input_bits",
            "actual_configurable_digital_input_bits",
            "analog_io_types",
            "euromap67_input_bits",
            "euromap67_output_bits",
            "tool_mode",
            "tool_analog_input_types",
            "tool_output_mode",
            "tool_digital_output0_mode",
            "tool_digital_output1_mode",
            "script_control_line",
            "time_scale_source",
            "encoder0_raw",
            "encoder1_raw",
        ):
            getters[name] = constant(0)
        for name in (
            "actual_momentum",
            "standard_analog_input0",
            "standard_analog_input1",
            "euromap67_24V_voltage",
            "euromap67_24V_current",
            "tool_analog_input0",
            "tool_analog_input1",
            "joint_position_deviation_ratio",
            "collision_detection_ratio",
            "actual_robot_energy_consumed",
            "actual_robot_braking_energy_dissipated",
        ):
            getters[name] = constant(0.0)
        return getters

    def _elbow(self) -> list[float]:
        """The elbow (joint 3's origin) in the base frame [m]."""
        self._tcp("actual")
        return [float(v) for v in self._kinematics["actual"].oMi[3].translation]
