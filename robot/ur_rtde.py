"""The real UR5e behind the :class:`~robot.backend.Backend` protocol, through ur-rtde.

Tested through ur-rtde 1.6.5 (the real client library, the ``real`` extra) against the
project's UR controller emulator (``handover ur-emulator``, :mod:`handover.emulator`): the
connection and the controller checks below, the RTDE stream, servoJ through ur-rtde's
control script and its register mailbox, zeroFtSensor and setPayload, the Robotiq URCap
socket and the tool digital output, a protective stop, a stopped program and a lost
connection, and whole handover episodes. What only a robot can show: the signs and frame
of the real ``ft_raw_wrench`` (this project takes it as the sensor/flange frame, as its
compensation expects; check by pushing along the tool z axis), how the real servo tracks
servoJ targets (the emulator's servo is the simulated arm's), the real gripper's timing and
grip, the real network's latency and jitter. Try it first at reduced speed, standing at the
emergency stop.

- State: ``getActualQ``, ``getActualQd``, ``getFtRawWrench`` (the wrist sensor's raw,
  uncompensated wrench) and ``getTimestamp`` from ``rtde_receive.RTDEReceiveInterface(ip,
  500.0, FIELDS)``; each :meth:`~UrRtdeBackend.read` also checks the robot mode (RUNNING),
  the safety mode (NORMAL or REDUCED), the runtime state (the control script PLAYING) and
  that the stream is fresh, and raises :class:`~robot.errors.RobotStopped` or
  :class:`~robot.errors.BackendError` naming what the controller reported. The loop's time
  is the controller's (the RTDE timestamp); a read that finds no package newer than the
  last waits up to ``fresh_wait_s`` for one, and if none comes returns the last one again
  (its time a microsecond on: the readings repeat, which the frozen-sensor rule counts).
- Before connecting the control interface (which uploads ur-rtde's control script) the
  robot must be RUNNING with its safety mode NORMAL; otherwise the constructor refuses with
  what to do (power on, release the brakes, unlock the protective stop).
- Motion: ``servoJ(q, 0, 0, dt, lookahead_time, gain)`` every cycle on
  ``rtde_control.RTDEControlInterface(ip, 500.0)``; ``zeroFtSensor`` and ``setPayload``.
- Pacing in :meth:`UrRtdeBackend.sync`: ur-rtde's ``initPeriod()`` / ``waitPeriod(t_start)``
  by default (each period counted from the start of that cycle), or an injected pacer with a
  ``wait()`` method, such as the application's absolute-deadline clock that counts overruns.
- Gripper, configurable: a Robotiq 2F through its URCap's ASCII socket (port 63352, as
  ur-rtde's ``robotiq_gripper`` example does it) or the tool digital outputs
  (``rtde_io.RTDEIOInterface.setToolDigitalOut``), or none.

Fail-safe: the gripper moves only when :meth:`UrRtdeBackend.set_gripper` asks it to; a fault,
a stop, a lost connection, an exception or :meth:`~UrRtdeBackend.close` never opens it. A
servo target that jumps more than ``max_step_rad`` from the last one (or from the actual
joints on the first cycle) is refused with :class:`~robot.errors.BackendError` before it
reaches the arm.
"""

from __future__ import annotations

import collections
import ipaddress
import logging
import math
import os
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from robot.backend import BackendContext, GripperState, RobotState
from robot.errors import BackendError, MissingExtraError, ParameterError, RobotStopped
from robot.ur_gripper import (
    RobotiqParams,
    RobotiqSocketGripper,
    ToolOutputGripper,
    ToolOutputParams,
)
from robot.ur_modes import (
    ROBOT_MODES,
    ROBOT_RUNNING,
    RUNTIME_PLAYING,
    RUNTIME_STATES,
    SAFETY_EMERGENCY,
    SAFETY_MODES,
    SAFETY_NORMAL,
    SAFETY_PROTECTIVE_STOP,
    SAFETY_REDUCED,
)

_LOG = logging.getLogger(__name__)

INSTALL_HINT = "pip install 'haptic-handover[real]'"
_HOSTNAME = re.compile(
    r"^(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$"
)

GripperKind = Literal["robotiq", "tool_output", "none"]

#: The RTDE fields the backend subscribes to.
FIELDS = [
    "timestamp",
    "actual_q",
    "actual_qd",
    "ft_raw_wrench",
    "robot_mode",
    "safety_mode",
    "runtime_state",
    "robot_status_bits",
    "safety_status_bits",
    "actual_digital_output_bits",
]
#: Where the tool digital outputs sit in ``actual_digital_output_bits``.
_TOOL_OUTPUT_BIT = 16
#: How long the receive interface may take to see the control script running [s].
_PROGRAM_START_TIMEOUT_S = 2.0
#: How often a read waiting for a fresh package looks for it [s].
_POLL_S = 5e-5
#: How long a refused servoJ waits for the receive stream to show why [s] (the episode is
#: ending either way; a stop reads better than a bare refusal).
_REFUSAL_DIAGNOSIS_S = 0.25
#: How far the loop's time moves on when a read repeats the controller's last package [s].
_REPEAT_STEP_S = 1e-6
#: How long stopping the servo and the script may take in :meth:`UrRtdeBackend.close` [s].
CLOSE_TIMEOUT_S = 3.0


def _check_range(name: str, value: object, low: float, high: float) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or not low <= float(value) <= high:  # type: ignore[arg-type]
        raise ParameterError(name, value, f"must be within [{low}, {high}]")


def check_robot_address(robot_ip: object) -> str:
    """``robot_ip`` if it is an IP address or a host name; else ParameterError."""
    if not isinstance(robot_ip, str) or not robot_ip:
        raise ParameterError("robot_ip", robot_ip, "expected the robot's IP address or host name")
    try:
        ipaddress.ip_address(robot_ip)
    except ValueError:
        if not _HOSTNAME.match(robot_ip) or robot_ip.replace(".", "").isdigit():
            raise ParameterError(
                "robot_ip", robot_ip, "expected an IP address (e.g. 192.168.1.10) or host name"
            ) from None
    return robot_ip


@dataclass(frozen=True, kw_only=True)
class UrRtdeConfig:
    """How to drive the real arm; loaded from TOML by the application (``[ur]``)."""

    robot_ip: str
    frequency_hz: float = 500.0  # RTDE and control rate (e-Series: up to 500 Hz)
    lookahead_time_s: float = 0.03  # servoJ lookahead [0.03, 0.2] s: smooths, adds lag
    servo_gain: float = 300.0  # servoJ proportional gain [100, 2000]
    max_step_rad: float = 0.02  # largest servo target change per cycle (10 rad/s at 500 Hz)
    stale_timeout_s: float = 0.5  # no new RTDE timestamp this long: the connection is lost
    #: How a cycle ends: "stream" waits for the controller's next RTDE package (the
    #: controller's 500 Hz stream is the loop's clock: one fresh package per cycle);
    #: "period" waits out the period on this computer's clock (the injected pacer, or
    #: ur-rtde's waitPeriod): two clocks, so a read now and then repeats a package.
    pacing: Literal["stream", "period"] = "stream"
    #: With "period" pacing, a read that finds no package newer than the last one waits up
    #: to this long for it [s] (0: never wait).
    fresh_wait_s: float = 0.001
    #: 1-99: run the control loop (and the ur-rtde threads it starts) under SCHED_FIFO at this
    #: priority (Linux, needs CAP_SYS_NICE); 0: the operating system's normal scheduling.
    realtime_priority: int = 0
    gripper: GripperKind = "robotiq"
    robotiq: RobotiqParams = field(default_factory=RobotiqParams)
    tool_output: ToolOutputParams = field(default_factory=ToolOutputParams)

    def __post_init__(self) -> None:
        check_robot_address(self.robot_ip)
        _check_range("frequency_hz", self.frequency_hz, 1.0, 500.0)
        _check_range("lookahead_time_s", self.lookahead_time_s, 0.03, 0.2)
        _check_range("servo_gain", self.servo_gain, 100.0, 2000.0)
        _check_range("max_step_rad", self.max_step_rad, 1e-4, 0.1)
        _check_range("stale_timeout_s", self.stale_timeout_s, 0.01, 5.0)
        _check_range("fresh_wait_s", self.fresh_wait_s, 0.0, 1.0 / self.frequency_hz)
        if (
            isinstance(self.realtime_priority, bool)
            or not isinstance(self.realtime_priority, int)
            or not 0 <= self.realtime_priority <= 99
        ):
            raise ParameterError(
                "realtime_priority", self.realtime_priority, "expected an integer in [0, 99]"
            )
        if self.pacing not in ("stream", "period"):
            raise ParameterError("pacing", self.pacing, "expected stream or period")
        if self.gripper not in ("robotiq", "tool_output", "none"):
            raise ParameterError("gripper", self.gripper, "expected robotiq, tool_output or none")

    @property
    def period_s(self) -> float:
        return 1.0 / self.frequency_hz


class CyclePacer(Protocol):
    """Anything that ends a control cycle by waiting for the next one."""

    def wait(self) -> float: ...


def import_ur_rtde() -> tuple[Any, Any, Any]:
    """The ``rtde_control``, ``rtde_receive`` and ``rtde_io`` modules of ur-rtde.

    Raises :class:`~robot.errors.MissingExtraError` naming the install command when the
    ``real`` extra is not installed.
    """
    try:
        import rtde_control  # type: ignore[import-not-found]
        import rtde_io  # type: ignore[import-not-found]
        import rtde_receive  # type: ignore[import-not-found]
    except ImportError as exc:
        raise MissingExtraError(
            f"the real UR5e backend needs ur-rtde, which is not installed: {INSTALL_HINT}"
        ) from exc
    return rtde_control, rtde_receive, rtde_io


def stop_of(robot_mode: int, safety_mode: int, runtime_state: int) -> RobotStopped | None:
    """Why the controller is not running the arm, from its three modes, or None."""
    if safety_mode == SAFETY_PROTECTIVE_STOP:
        return RobotStopped("protective_stop", "protective stop (safety mode PROTECTIVE_STOP)")
    if safety_mode in SAFETY_EMERGENCY:
        return RobotStopped("emergency_stop", f"emergency stop ({SAFETY_MODES[safety_mode]})")
    if safety_mode not in (SAFETY_NORMAL, SAFETY_REDUCED):
        name = SAFETY_MODES.get(safety_mode, str(safety_mode))
        return RobotStopped("safety", f"safety mode {name}")
    if robot_mode != ROBOT_RUNNING:
        name = ROBOT_MODES.get(robot_mode, str(robot_mode))
        return RobotStopped("not_running", f"robot mode {name} (not RUNNING)")
    if runtime_state != RUNTIME_PLAYING:
        name = RUNTIME_STATES.get(runtime_state, str(runtime_state))
        return RobotStopped("program_stopped", f"the control script stopped (runtime state {name})")
    return None


def set_realtime_priority(priority: int) -> Callable[[], None]:
    """SCHED_FIFO at ``priority`` for the calling thread; the threads it starts inherit it,
    the processes it starts do not (``SCHED_RESET_ON_FORK``: the episode log's writer).
    Returns a function that restores the thread's scheduling as it was (0: nothing done)."""
    if priority <= 0:
        return lambda: None
    try:
        before = os.sched_getscheduler(0), os.sched_getparam(0)
        policy = os.SCHED_FIFO | os.SCHED_RESET_ON_FORK
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        raise BackendError(
            f"realtime_priority = {priority}: the operating system refused SCHED_FIFO ({exc})"
        ) from exc

    def restore() -> None:
        try:
            os.sched_setscheduler(0, before[0], before[1])
        except OSError as exc:
            _LOG.warning("could not restore the scheduling policy: %s", exc)

    return restore


class UrRtdeBackend(BackendContext):
    """The real UR5e at ``config.robot_ip`` at 500 Hz; see the module docstring.

    ``pacer``: None paces :meth:`sync` with ur-rtde's ``initPeriod``/``waitPeriod``; pass the
    application's deadline clock for absolute ticks with overrun counting.
    """

    def __init__(self, config: UrRtdeConfig, pacer: CyclePacer | None = None) -> None:
        if not isinstance(config, UrRtdeConfig):
            raise ParameterError("config", config, "must be a UrRtdeConfig")
        rtde_control, rtde_receive, rtde_io = import_ur_rtde()
        self.config = config
        self.period_s = config.period_s
        self._pacer = pacer
        self.last_slack_s: float | None = None  # the pacer's slack of the last cycle [s]
        #: Stream pacing's figures: cycles, overruns (cycles that ended after the stream had
        #: moved on by two or more packages) and the packages they missed.
        self.stream_cycles = 0
        self.stream_overruns = 0
        self.stream_missed = 0
        self.stream_slacks: collections.deque[float] = collections.deque(maxlen=30_000)
        self._closed = False
        self._ctl: Any = None
        self._rx: Any = None
        self._io: Any = None
        self._robotiq: RobotiqSocketGripper | None = None
        self._tool: ToolOutputGripper | None = None
        ip = config.robot_ip
        try:
            self._rx = rtde_receive.RTDEReceiveInterface(ip, config.frequency_hz, FIELDS)
        except Exception as exc:  # ur-rtde raises RuntimeError (and others) from C++
            self.close()
            raise BackendError(f"cannot reach the UR5e at {ip} over RTDE: {exc}") from exc
        stopped = self._controller_stop(require_program=False)
        if stopped is not None:
            self.close()
            raise BackendError(
                f"the UR5e at {ip} cannot take commands: {stopped.reason}; "
                + _REMEDY.get(stopped.kind, "clear it on the pendant")
            )
        try:
            self._ctl = rtde_control.RTDEControlInterface(ip, config.frequency_hz)
            if config.gripper == "tool_output":
                self._io = rtde_io.RTDEIOInterface(ip)
        except Exception as exc:
            self.close()
            raise BackendError(f"cannot take control of the UR5e at {ip}: {exc}") from exc
        # The two interfaces are two streams: the receive interface may not have seen the
        # control script start yet when the control interface returns.
        deadline = time.monotonic() + _PROGRAM_START_TIMEOUT_S
        while int(self._rx.getRuntimeState()) != RUNTIME_PLAYING:
            if time.monotonic() > deadline:
                self.close()
                raise BackendError(f"the control script did not start on the UR5e at {ip}")
            time.sleep(0.002)
        try:
            if config.gripper == "robotiq":
                self._robotiq = RobotiqSocketGripper(ip, config.robotiq)
            elif config.gripper == "tool_output":
                params = config.tool_output
                bits = int(self._rx.getActualDigitalOutputBits())
                level = bool(bits >> (_TOOL_OUTPUT_BIT + params.pin) & 1)
                closed = level == params.closed_level  # as the output stands now
                self._tool = ToolOutputGripper(self._io, params, closed=closed)
        except BaseException:
            self.close()
            raise
        self._t0_s = float(self._rx.getTimestamp())
        self._last_stamp = self._t0_s
        self._read_stamp = self._t0_s  # the package the last read returned
        self._last_fresh = time.monotonic()
        self._t_s = -1.0
        self._last_target: np.ndarray | None = None
        self._last_q = np.asarray(self._rx.getActualQ(), dtype=float)
        self._t_cycle = self._ctl.initPeriod()

    # --- Backend protocol -------------------------------------------------------------

    def read(self) -> RobotState:
        """Actual joints [rad], [rad/s], the raw wrist wrench (sensor frame), the gripper.

        Raises :class:`~robot.errors.RobotStopped` when the controller stopped the arm and
        :class:`~robot.errors.BackendError` when the connection is lost or stale."""
        self._check_open()
        rx = self._rx
        ip = self.config.robot_ip
        if not rx.isConnected():
            raise BackendError(f"lost the RTDE connection to the UR5e at {ip}")
        stopped = self._controller_stop(require_program=True)
        if stopped is not None:
            raise stopped
        stamp = float(rx.getTimestamp())
        now = time.monotonic()
        if (
            stamp == self._last_stamp
            and self.config.pacing == "period"
            and self.config.fresh_wait_s
        ):
            until = now + self.config.fresh_wait_s
            while stamp == self._last_stamp and now < until:
                time.sleep(_POLL_S)
                stamp = float(rx.getTimestamp())
                now = time.monotonic()
        if stamp != self._last_stamp:
            self._last_stamp = stamp
            self._last_fresh = now
        elif now - self._last_fresh > self.config.stale_timeout_s:
            raise BackendError(
                f"no new RTDE data from the UR5e at {ip} for "
                f"{now - self._last_fresh:.2f} s (the connection is lost)"
            )
        q = np.asarray(rx.getActualQ(), dtype=float)
        dq = np.asarray(rx.getActualQd(), dtype=float)
        wrench = np.asarray(rx.getFtRawWrench(), dtype=float)
        if q.shape != (6,) or dq.shape != (6,) or wrench.shape != (6,):
            raise BackendError(f"RTDE gave no complete state from the UR5e at {ip}")
        self._last_q = q
        # The loop's time is the controller's (its RTDE timestamp since the first read). A read
        # between two of its packages repeats the last one: the readings repeat (the frozen-
        # sensor rule counts them) and the time moves on by a microsecond, so that it still
        # increases, as the detector requires.
        self._t_s = max(stamp - self._t0_s, self._t_s + _REPEAT_STEP_S)
        self._read_stamp = stamp
        gripper, opening = self._gripper_state(self._t_s)
        return RobotState(self._t_s, q, dq, wrench, gripper, opening)

    def command_joints(self, q_target_rad: np.ndarray) -> None:
        """servoJ to ``q_target_rad`` [rad] (6,); a jump over ``max_step_rad`` is refused."""
        self._check_open()
        q = np.asarray(q_target_rad, dtype=float)
        if q.shape != (6,) or not np.isfinite(q).all():
            raise ParameterError("q_target_rad", q_target_rad, "expected 6 finite angles")
        reference = self._last_q if self._last_target is None else self._last_target
        step_rad = float(np.max(np.abs(q - reference)))
        if step_rad > self.config.max_step_rad:
            raise BackendError(
                f"refusing a servo target {step_rad:.4f} rad away in one cycle "
                f"(max_step_rad = {self.config.max_step_rad})"
            )
        try:
            ok = self._ctl.servoJ(
                q.tolist(),
                0.0,
                0.0,
                self.period_s,
                self.config.lookahead_time_s,
                self.config.servo_gain,
            )
        except Exception as exc:  # ur-rtde's reconnect attempt failed: the link is gone
            raise BackendError(
                f"servoJ to the UR5e at {self.config.robot_ip} failed: {exc}"
            ) from exc
        if ok is False:
            # The refusal comes through the control interface; the stop that caused it
            # reaches the receive interface's stream a few packages later.
            deadline = time.monotonic() + _REFUSAL_DIAGNOSIS_S
            while True:
                stopped = self._controller_stop(require_program=True)
                if stopped is not None:
                    raise stopped
                if time.monotonic() > deadline:
                    break
                time.sleep(_POLL_S)
            raise BackendError(f"servoJ was refused by the UR5e at {self.config.robot_ip}")
        self._last_target = q

    def set_gripper(self, closed: bool) -> None:
        """Close (True) or open (False) the configured gripper.

        With ``gripper = "none"`` (motion and sensing only) this does nothing and the state
        reads CLOSED, so the controller never believes it has let go.
        """
        self._check_open()
        if self._robotiq is not None:
            self._robotiq.command(closed)
        elif self._tool is not None:
            self._tool.command(closed, self._t_s)

    def sync(self) -> None:
        """Wait for the next cycle: the controller's next package ("stream" pacing), else the
        pacer or ur-rtde's waitPeriod.

        ``last_slack_s`` is this cycle's slack [s]: how long it waited, negative when it
        overran (the loop can pass that on as ``cycle_overrun``).
        """
        self._check_open()
        if self.config.pacing == "stream":
            self.last_slack_s = self._wait_for_stream()
        elif self._pacer is not None:
            self.last_slack_s = self._pacer.wait()
        else:
            self._ctl.waitPeriod(self._t_cycle)
            self._t_cycle = self._ctl.initPeriod()

    def close(self) -> None:
        """Stop servoing and the control script, disconnect; never opens the gripper.

        The stop commands are skipped when the connection is already gone (ur-rtde would
        wait for an answer that cannot come) and given at most ``CLOSE_TIMEOUT_S``."""
        if self._closed:
            return
        self._closed = True
        ctl, rx = self._ctl, self._rx
        if ctl is not None and rx is not None and _connected(ctl) and _connected(rx):
            self._bounded(lambda: (ctl.servoStop(), ctl.stopScript()), "servoStop/stopScript")
        for owner, method in ((ctl, "disconnect"), (rx, "disconnect"), (self._io, "disconnect")):
            if owner is None:
                continue
            try:
                getattr(owner, method)()
            except Exception as exc:  # best effort: close must not mask the original error
                _LOG.warning("UR5e %s: %s failed: %s", self.config.robot_ip, method, exc)
        if self._robotiq is not None:
            self._robotiq.close()

    def _wait_for_stream(self) -> float:
        """Wait until a package newer than the one last read has arrived; the slack [s].

        Already one newer: on time (0). Already two or more: the cycle overran by that many
        periods (negative slack, counted). None: wait for it (positive slack); none within
        ``stale_timeout_s``: the connection is lost (BackendError)."""
        rx = self._rx
        period = self.period_s
        self.stream_cycles += 1
        stamp = float(rx.getTimestamp())
        if stamp != self._read_stamp:
            behind = round((stamp - self._read_stamp) / period) - 1
            slack = -behind * period if behind > 0 else 0.0
            if behind > 0:
                self.stream_overruns += 1
                self.stream_missed += behind
        else:
            start = time.monotonic()
            while stamp == self._read_stamp:
                if time.monotonic() - start > self.config.stale_timeout_s:
                    raise BackendError(
                        f"no new RTDE data from the UR5e at {self.config.robot_ip} for "
                        f"{self.config.stale_timeout_s:.2f} s (the connection is lost)"
                    )
                if not rx.isConnected():
                    raise BackendError(
                        f"lost the RTDE connection to the UR5e at {self.config.robot_ip}"
                    )
                time.sleep(_POLL_S)
                stamp = float(rx.getTimestamp())
            slack = time.monotonic() - start
        self.stream_slacks.append(slack)
        return slack

    def _bounded(self, call: Any, what: str) -> None:
        """Run ``call`` in a helper thread for at most ``CLOSE_TIMEOUT_S``."""
        errors: list[BaseException] = []

        def run() -> None:
            try:
                call()
            except Exception as exc:
                errors.append(exc)

        worker = threading.Thread(target=run, name="ur-rtde-close", daemon=True)
        worker.start()
        worker.join(CLOSE_TIMEOUT_S)
        if worker.is_alive():
            _LOG.warning("UR5e %s: %s did not finish", self.config.robot_ip, what)
        elif errors:
            _LOG.warning("UR5e %s: %s failed: %s", self.config.robot_ip, what, errors[0])

    # --- the real arm's own operations ------------------------------------------------

    def zero_ft_sensor(self) -> None:
        """Zero the wrist sensor (do it with no contact, the arm still)."""
        self._check_open()
        self._ctl.zeroFtSensor()

    def set_payload(self, mass_kg: float, cog_flange_m: np.ndarray) -> None:
        """Tell the controller the payload: mass [kg] and centre of mass [m] in the flange frame."""
        self._check_open()
        _check_range("mass_kg", mass_kg, 0.0, 5.0)
        cog = np.asarray(cog_flange_m, dtype=float)
        if cog.shape != (3,) or not np.isfinite(cog).all() or np.abs(cog).max() > 0.5:
            raise ParameterError(
                "cog_flange_m", cog_flange_m, "expected 3 finite values within 0.5 m"
            )
        self._ctl.setPayload(float(mass_kg), cog.tolist())

    # --- internals --------------------------------------------------------------------

    def _controller_stop(self, *, require_program: bool) -> RobotStopped | None:
        rx = self._rx
        runtime = int(rx.getRuntimeState()) if require_program else RUNTIME_PLAYING
        return stop_of(int(rx.getRobotMode()), int(rx.getSafetyMode()), runtime)

    def _gripper_state(self, t_s: float) -> tuple[GripperState, float]:
        if self._robotiq is not None:
            self._robotiq.poll()
            return self._robotiq.state, self._robotiq.opening
        if self._tool is not None:
            return self._tool.state(t_s)
        return GripperState.CLOSED, 0.0

    def _check_open(self) -> None:
        if self._closed:
            raise BackendError(f"the UR5e backend for {self.config.robot_ip} is closed")


#: What to do about each kind of stop, before connecting.
_REMEDY = {
    "protective_stop": "inspect the cause, then unlock the protective stop on the pendant",
    "emergency_stop": "release the emergency stop and reset the safety system",
    "not_running": "power the arm on and release the brakes",
}


def _connected(interface: Any) -> bool:
    try:
        return bool(interface.isConnected())
    except Exception:
        return False
