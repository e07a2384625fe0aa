"""Before anything moves: what a UR controller says about itself, and what is wrong with it.

:func:`read_dashboard` asks the dashboard server (port 29999, through ur-rtde's
``DashboardClient``) for the PolyScope version, serial number, robot model, loaded program,
program state, robot mode, safety status and remote control. :func:`run_preflight` adds
what RTDE streams for ``sample_s`` seconds (through ur-rtde's ``RTDEReceiveInterface``):
controller version, robot mode, safety mode, runtime state, the payload set on the
controller, the raw wrist wrench at rest (mean and noise per axis) and the packet rate
actually received; it compares them with what the handover controller needs and lists every
problem in plain words. Nothing is uploaded and nothing moves: only reading interfaces are
opened.

The project's UR controller emulator (``handover ur-emulator``) reports its scenario as the
loaded program ``/programs/handover-emulator/<scenario>.urp``; :func:`emulator_scenario` reads
it back (None for a real robot's program).
"""

from __future__ import annotations

import math
import re
import socket
import struct
import threading
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from robot.errors import BackendError, MissingExtraError
from robot.model import InertialParams
from robot.ur_modes import (
    ROBOT_MODES,
    ROBOT_RUNNING,
    RUNTIME_PLAYING,
    RUNTIME_STATES,
    SAFETY_MODES,
    SAFETY_NORMAL,
    SAFETY_REDUCED,
)

#: Where the emulator's scenarios appear as programs.
EMULATOR_PROGRAM_DIR = "/programs/handover-emulator/"
_EMULATOR_PROGRAM = re.compile(re.escape(EMULATOR_PROGRAM_DIR) + r"([A-Za-z0-9_.-]+)\.urp")
#: ``ft_raw_wrench`` exists from PolyScope 5.9 on (ur-rtde records it from then).
FT_RAW_WRENCH_SINCE = (5, 9)
#: RTDE fields the preflight reads.
PREFLIGHT_FIELDS = [
    "timestamp",
    "actual_q",
    "robot_mode",
    "safety_mode",
    "runtime_state",
    "robot_status_bits",
    "safety_status_bits",
    "ft_raw_wrench",
    "payload",
    "payload_cog",
]

#: Limits the preflight checks against.
PAYLOAD_MASS_TOLERANCE_KG = 0.1
PAYLOAD_COG_TOLERANCE_M = 0.02
WRENCH_NOISE_MAX_N = 1.0  # [N] per force axis, std at rest (UR e-Series: ~0.1-0.2 N)
WRENCH_NOISE_MAX_NM = 0.05  # [Nm] per torque axis
WRENCH_RANGE_N = 50.0  # [N] the wrist sensor's range per force axis
RATE_MIN_FRACTION = 0.9  # of the requested RTDE frequency


def emulator_program(scenario: str) -> str:
    """The loaded-program path under which the emulator reports ``scenario``."""
    return f"{EMULATOR_PROGRAM_DIR}{scenario}.urp"


def emulator_scenario(loaded_program: str) -> str | None:
    """The emulator's scenario named in a ``get loaded program`` reply, or None."""
    match = _EMULATOR_PROGRAM.search(loaded_program)
    return match.group(1) if match else None


def _import_dashboard() -> Any:
    try:
        import dashboard_client  # type: ignore[import-not-found]
    except ImportError as exc:
        raise MissingExtraError(
            "the robot preflight needs ur-rtde: pip install 'haptic-handover[real]'"
        ) from exc
    return dashboard_client


def _import_receive() -> Any:
    try:
        import rtde_receive  # type: ignore[import-not-found]
    except ImportError as exc:
        raise MissingExtraError(
            "the robot preflight needs ur-rtde: pip install 'haptic-handover[real]'"
        ) from exc
    return rtde_receive


@dataclass(frozen=True)
class DashboardInfo:
    """The dashboard server's answers, as text."""

    polyscope_version: str
    serial_number: str
    robot_model: str
    loaded_program: str
    program_state: str
    robot_mode: str
    safety_status: str
    remote_control: bool | None  # None: this PolyScope has no such query


def read_dashboard(robot_ip: str) -> DashboardInfo:
    """Ask the dashboard server at ``robot_ip``; BackendError if it does not answer."""
    module = _import_dashboard()
    client = module.DashboardClient(robot_ip)
    try:
        client.connect()
        version = str(client.polyscopeVersion())
        try:
            serial = str(client.getSerialNumber())
        except RuntimeError as exc:  # older PolyScope: no serial number query
            serial = f"unknown ({exc})"
        remote: bool | None = None
        parts = [int(p) for p in re.findall(r"\d+", version)[:2]]
        if parts[:1] == [5] and len(parts) > 1 and parts[1] > 5:
            remote = bool(client.isInRemoteControl())
        return DashboardInfo(
            polyscope_version=version,
            serial_number=serial,
            robot_model=str(client.getRobotModel()),
            loaded_program=str(client.getLoadedProgram()),
            program_state=str(client.programState()),
            robot_mode=str(client.robotmode()),
            safety_status=str(client.safetystatus()),
            remote_control=remote,
        )
    except RuntimeError as exc:  # ur-rtde's C++ errors: no server, timeout
        raise BackendError(
            f"the dashboard server at {robot_ip}:29999 did not answer: {exc}"
        ) from exc
    finally:
        try:
            client.disconnect()
        except RuntimeError:
            pass


def read_controller_version(robot_ip: str, timeout_s: float = 2.0) -> tuple[int, int, int, int]:
    """The controller version RTDE reports (major, minor, bugfix, build): protocol version 2
    requested, then ``get controller version``, on a connection of its own."""
    try:
        with socket.create_connection((robot_ip, 30004), timeout=timeout_s) as sock:
            sock.sendall(struct.pack(">HBH", 5, ord("V"), 2))
            _read_packet(sock, ord("V"))
            sock.sendall(struct.pack(">HB", 3, ord("v")))
            payload = _read_packet(sock, ord("v"))
    except OSError as exc:
        raise BackendError(f"RTDE at {robot_ip}:30004 did not answer: {exc}") from exc
    if len(payload) != 16:
        raise BackendError(f"RTDE at {robot_ip}: a controller version of {len(payload)} bytes")
    major, minor, bugfix, build = struct.unpack(">IIII", payload)
    return major, minor, bugfix, build


@dataclass
class StreamRate:
    """What an RTDE connection of its own received: packets per second, and the gaps."""

    received_hz: float
    missed: int  # packages the controller's timestamps say never arrived
    max_gap_s: float  # longest time between two packages, controller time


def measure_rtde_rate(robot_ip: str, frequency_hz: float, seconds: float) -> StreamRate:
    """Subscribe to ``timestamp`` at ``frequency_hz`` on a connection of its own and count
    the data packages that arrive in ``seconds`` (wall time)."""
    period = 1.0 / frequency_hz
    try:
        with socket.create_connection((robot_ip, 30004), timeout=2.0) as sock:
            sock.sendall(struct.pack(">HBH", 5, ord("V"), 2))
            _read_packet(sock, ord("V"))
            names = b"timestamp"
            sock.sendall(struct.pack(">HBd", 3 + 8 + len(names), ord("O"), frequency_hz) + names)
            setup = _read_packet(sock, ord("O"))
            if setup[1:] != b"DOUBLE":
                raise BackendError(f"RTDE at {robot_ip}: timestamp answered {setup[1:]!r}")
            sock.sendall(struct.pack(">HB", 3, ord("S")))
            _read_packet(sock, ord("S"))
            stamps: list[float] = []
            start = time.perf_counter()
            while time.perf_counter() - start < seconds:
                payload = _read_packet(sock, ord("U"))
                stamps.append(struct.unpack(">d", payload[1:9])[0])
            elapsed = time.perf_counter() - start
            sock.sendall(struct.pack(">HB", 3, ord("P")))
    except OSError as exc:
        raise BackendError(f"RTDE at {robot_ip}:30004 did not stream: {exc}") from exc
    gaps = np.diff(stamps) if len(stamps) > 1 else np.zeros(1)
    missed = int(np.sum(np.maximum(np.round(gaps / period) - 1.0, 0.0)))
    return StreamRate(
        received_hz=round(len(stamps) / elapsed, 1),
        missed=missed,
        max_gap_s=round(float(gaps.max()), 4),
    )


def _read_packet(sock: socket.socket, command: int) -> bytes:
    """The payload of the next packet with ``command`` (text messages before it skipped)."""
    while True:
        header = _read_exactly(sock, 3)
        size, got = struct.unpack(">HB", header)
        payload = _read_exactly(sock, size - 3)
        if got == command:
            return payload


def _read_exactly(sock: socket.socket, n: int) -> bytes:
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise OSError("connection closed")
        data += chunk
    return data


def version_tuple(text: str) -> tuple[int, ...]:
    """``"5.21.0.0"`` -> (5, 21, 0, 0); digits found in ``text``, at most four."""
    return tuple(int(p) for p in re.findall(r"\d+", text)[:4])


@dataclass
class WrenchAtRest:
    """The raw wrist reading over the sample: mean and standard deviation per axis."""

    mean: list[float]
    std: list[float]
    samples: int


@dataclass
class PreflightReport:
    """What the controller said and what is wrong (``problems`` empty: good to go)."""

    robot_ip: str
    polyscope_version: str
    controller_version: str
    serial_number: str
    robot_model: str
    loaded_program: str
    emulator_scenario: str | None
    robot_mode: str
    safety_mode: str
    runtime_state: str
    remote_control: bool | None
    payload_kg: float | None
    payload_cog_m: list[float] | None
    expected_payload_kg: float
    expected_payload_cog_m: list[float]
    wrench_at_rest: WrenchAtRest | None
    rtde_rate_hz: float
    rtde_requested_hz: float
    rtde_missed: int
    rtde_max_gap_s: float
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["ok"] = self.ok
        return out


def _finite(values: list[float]) -> bool:
    return all(math.isfinite(v) for v in values)


def run_preflight(
    robot_ip: str,
    expected_payload: InertialParams,
    *,
    sample_s: float = 1.0,
    frequency_hz: float = 500.0,
) -> PreflightReport:
    """Read the controller at ``robot_ip`` for ``sample_s`` seconds and judge it.

    ``expected_payload``: what the controller should carry (the configured gripper). Raises
    BackendError when the controller cannot be reached at all."""
    dash = read_dashboard(robot_ip)
    controller_version = ".".join(str(v) for v in read_controller_version(robot_ip))
    version = version_tuple(dash.polyscope_version)
    fields = list(PREFLIGHT_FIELDS)
    problems: list[str] = []
    notes: list[str] = []
    has_raw = len(version) >= 2 and version[:2] >= FT_RAW_WRENCH_SINCE
    if not has_raw:
        fields.remove("ft_raw_wrench")
        problems.append(
            f"PolyScope {dash.polyscope_version} has no ft_raw_wrench (needs 5.9 or later): "
            "the handover controller reads the raw wrist wrench"
        )
    rates: list[StreamRate | BaseException] = []

    def measure() -> None:
        try:
            rates.append(measure_rtde_rate(robot_ip, frequency_hz, sample_s))
        except BaseException as exc:
            rates.append(exc)

    meter = threading.Thread(target=measure, name="rtde-rate", daemon=True)
    meter.start()
    module = _import_receive()
    try:
        rx = module.RTDEReceiveInterface(robot_ip, frequency_hz, fields)
    except RuntimeError as exc:
        raise BackendError(f"RTDE at {robot_ip}:30004 did not answer: {exc}") from exc
    try:
        wrenches: list[list[float]] = []
        start = time.perf_counter()
        last = math.nan
        while time.perf_counter() - start < sample_s:
            if not rx.isConnected():
                raise BackendError(f"lost the RTDE connection to {robot_ip} during the check")
            stamp = float(rx.getTimestamp())
            if stamp != last and has_raw:
                last = stamp
                wrenches.append([float(v) for v in rx.getFtRawWrench()])
            time.sleep(0.0005)
        robot_mode = int(rx.getRobotMode())
        safety_mode = int(rx.getSafetyMode())
        runtime = int(rx.getRuntimeState())
        payload = float(rx.getPayload())
        cog = [float(v) for v in rx.getPayloadCog()]
    finally:
        rx.disconnect()
        meter.join(sample_s + 5.0)
    if not rates:
        raise BackendError(f"RTDE at {robot_ip}: the rate measurement did not finish")
    if isinstance(rates[0], BaseException):
        raise BackendError(f"RTDE at {robot_ip}: {rates[0]}") from rates[0]
    stream = rates[0]
    wrench: WrenchAtRest | None = None
    if wrenches:
        arr = np.asarray(wrenches, dtype=float)
        wrench = WrenchAtRest(
            mean=[round(float(v), 4) for v in arr.mean(axis=0)],
            std=[round(float(v), 4) for v in arr.std(axis=0)],
            samples=len(wrenches),
        )
    robot_name = ROBOT_MODES.get(robot_mode, str(robot_mode))
    safety_name = SAFETY_MODES.get(safety_mode, str(safety_mode))
    runtime_name = RUNTIME_STATES.get(runtime, str(runtime))
    if robot_mode != ROBOT_RUNNING:
        problems.append(
            f"robot mode {robot_name}: power the arm on and release the brakes "
            "(dashboard: power on, brake release)"
        )
    if safety_mode not in (SAFETY_NORMAL, SAFETY_REDUCED):
        problems.append(
            f"safety mode {safety_name}: clear it on the pendant (protective stop: "
            "inspect the cause, then unlock)"
        )
    elif safety_mode == SAFETY_REDUCED:
        notes.append("safety mode REDUCED: the arm runs within the reduced limits")
    if dash.remote_control is False:
        problems.append(
            "the robot is in local control: switch it to remote control on the pendant "
            "(ur-rtde must upload its control script)"
        )
    if runtime == RUNTIME_PLAYING:
        notes.append(
            f"a program is running ({dash.program_state}): ur-rtde stops it when it connects"
        )
    mass_error = abs(payload - expected_payload.mass_kg)
    cog_error = float(np.linalg.norm(np.subtract(cog, expected_payload.com_m)))
    if not math.isfinite(payload) or mass_error > PAYLOAD_MASS_TOLERANCE_KG:
        problems.append(
            f"payload on the controller {payload:.3f} kg, configured gripper "
            f"{expected_payload.mass_kg:.3f} kg: set the payload in the installation (the "
            "controller's own collision detection and gravity compensation use it)"
        )
    elif cog_error > PAYLOAD_COG_TOLERANCE_M:
        problems.append(
            f"payload centre of mass on the controller {cog} m, configured "
            f"{list(expected_payload.com_m)} m ({cog_error * 1000:.0f} mm apart)"
        )
    if wrench is not None:
        if not _finite(wrench.mean) or not _finite(wrench.std):
            problems.append("the raw wrist wrench is not finite: check the sensor")
        else:
            peak = max(abs(v) for v in wrench.mean[:3])
            if peak > 0.9 * WRENCH_RANGE_N:
                problems.append(
                    f"the raw wrist force at rest is {peak:.1f} N on one axis, near the "
                    f"sensor's {WRENCH_RANGE_N:.0f} N range: is something pressing on the tool?"
                )
            noise_n = max(wrench.std[:3])
            noise_nm = max(wrench.std[3:])
            if noise_n > WRENCH_NOISE_MAX_N or noise_nm > WRENCH_NOISE_MAX_NM:
                problems.append(
                    f"the raw wrist wrench is noisy at rest ({noise_n:.2f} N, {noise_nm:.3f} Nm "
                    f"std; expected below {WRENCH_NOISE_MAX_N} N, {WRENCH_NOISE_MAX_NM} Nm): "
                    "is the arm still, is something vibrating?"
                )
    elif has_raw:
        problems.append("no raw wrist wrench arrived during the check")
    if stream.received_hz < RATE_MIN_FRACTION * frequency_hz:
        problems.append(
            f"RTDE delivered {stream.received_hz:.0f} Hz of the {frequency_hz:.0f} Hz asked for "
            f"({stream.missed} packages missed, longest gap {stream.max_gap_s * 1e3:.0f} ms): "
            "check the network (a direct cable, no Wi-Fi) and the controller's load"
        )
    elif stream.max_gap_s > 0.02:
        notes.append(
            f"the RTDE stream paused for up to {stream.max_gap_s * 1e3:.0f} ms "
            f"({stream.missed} packages missed)"
        )
    return PreflightReport(
        robot_ip=robot_ip,
        polyscope_version=dash.polyscope_version,
        controller_version=controller_version,
        serial_number=dash.serial_number,
        robot_model=dash.robot_model,
        loaded_program=dash.loaded_program,
        emulator_scenario=emulator_scenario(dash.loaded_program),
        robot_mode=robot_name,
        safety_mode=safety_name,
        runtime_state=runtime_name,
        remote_control=dash.remote_control,
        payload_kg=payload,
        payload_cog_m=cog,
        expected_payload_kg=expected_payload.mass_kg,
        expected_payload_cog_m=list(expected_payload.com_m),
        wrench_at_rest=wrench,
        rtde_rate_hz=stream.received_hz,
        rtde_requested_hz=frequency_hz,
        rtde_missed=stream.missed,
        rtde_max_gap_s=stream.max_gap_s,
        problems=problems,
        notes=notes,
    )
