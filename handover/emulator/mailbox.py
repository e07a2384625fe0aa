"""ur-rtde's control script as the emulator runs it: the register mailbox.

ur-rtde 1.6.5 uploads ``rtde_control.script`` to the script port; its main loop, once per
controller cycle, reads a command id from ``input_int_register_0`` (plus the script's
register offset, 0 or 24) and its arguments from the input double (and int) registers, and
answers in ``output_int_register_0``: 1 ready for a command, 2 done with it. Realtime
commands (servoJ and the like) are processed and answered ready on the cycle they arrive;
any other command is processed once, answered done when it has finished (a blocking movej
or stop takes many cycles), and the client's clear command (id 0) makes the script ready
again. ``output_int_register_2`` carries the asynchronous-operation progress word.

:class:`Mailbox` is that loop, stepped once per tick by the controller. It executes
moveJ (blocking and asynchronous), servoJ, servoStop, speedStop, stopJ, stopL, zeroFtSensor,
setPayload, setTcp, triggerProtectiveStop and stopScript. Any other command id is reported
(:attr:`Mailbox.error`) and stops the script, as a URScript runtime error stops a program:
ur-rtde's call then returns False ("RTDE control script is not running").
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Protocol

import numpy as np

from handover.emulator.servo import JointMotion, ServoLimit

#: ur-rtde's command ids (``RTDE::RobotCommand::Type``) and their API names.
COMMAND_NAMES: dict[int, str] = {
    0: "no command",
    1: "moveJ",
    2: "moveJ_IK",
    3: "moveL",
    4: "moveL_FK",
    6: "forceMode",
    7: "forceModeStop",
    8: "zeroFtSensor",
    9: "speedJ",
    10: "speedL",
    11: "servoJ",
    12: "servoC",
    13: "setStandardDigitalOut",
    14: "setToolDigitalOut",
    15: "speedStop",
    16: "servoStop",
    17: "setPayload",
    18: "teachMode",
    19: "endTeachMode",
    20: "forceModeSetDamping",
    21: "forceModeSetGainScaling",
    22: "setSpeedSlider",
    23: "setAnalogOutput",
    24: "servoL",
    25: "toolContact",
    26: "getStepTime",
    27: "getActualJointPositionsHistory",
    28: "getTargetWaypoint",
    29: "setTcp",
    30: "getInverseKinematics",
    31: "triggerProtectiveStop",
    33: "stopL",
    34: "stopJ",
    35: "setWatchdog",
    36: "isPoseWithinSafetyLimits",
    37: "isJointsWithinSafetyLimits",
    38: "getJointTorques",
    39: "poseTrans",
    40: "getTCPOffset",
    41: "jogStart",
    42: "jogStop",
    43: "getForwardKinematics",
    44: "getForwardKinematics",
    45: "movePath",
    46: "getInverseKinematics",
    47: "isSteady",
    48: "setConfigurableDigitalOut",
    49: "setInputIntRegister",
    50: "setInputDoubleRegister",
    51: "moveUntilContact",
    52: "freedriveMode",
    53: "endFreedriveMode",
    54: "getFreedriveStatus",
    55: "setExternalForceTorque",
    56: "ftRtdeInputEnable",
    57: "enableExternalFtSensor",
    58: "getActualToolFlangePose",
    59: "setGravity",
    60: "getInverseKinematicsHasSolution",
    61: "getInverseKinematicsHasSolution",
    62: "startContactDetection",
    63: "stopContactDetection",
    64: "readContactDetection",
    65: "setTargetPayload",
    66: "directTorque",
    67: "getMassMatrix",
    68: "getCoriolisAndCentrifugalTorques",
    69: "getTargetJointAccelerations",
    70: "getJacobian",
    71: "getJacobianTimeDerivative",
    255: "stopScript",
}
#: Commands the script answers ready on the cycle it processed them (its main loop's list).
REALTIME = frozenset({24, 11, 9, 10, 6, 25, 26, 27, 38, 58, 66, 67, 68, 69, 70, 71})
#: Commands this emulator executes.
SUPPORTED = frozenset({0, 1, 8, 11, 15, 16, 17, 29, 31, 33, 34, 255})
READY, DONE = 1, 2
STOP_SCRIPT = 255

_OFFSET = {
    "float": re.compile(r"global\s+reg_offset_float\s*=\s*(?:#[^\n]*\n)?\s*(\d+)"),
    "int": re.compile(r"global\s+reg_offset_int\s*=\s*(?:#[^\n]*\n)?\s*(\d+)"),
}


def is_control_script(program: str) -> bool:
    """Whether ``program`` is ur-rtde's control script (its mailbox loop)."""
    return "def rtde_control():" in program and "rtde_cmd()" in program


def register_offsets(program: str) -> tuple[int, int]:
    """(int, float) register offsets the client injected into its control script (0 or 24)."""
    found = []
    for kind in ("int", "float"):
        match = _OFFSET[kind].search(program)
        found.append(int(match.group(1)) if match else 0)
    return found[0], found[1]


class Machine(Protocol):
    """What the script can do on the emulated controller."""

    motion: JointMotion

    def read_input_int(self, index: int) -> int: ...

    def read_input_float(self, index: int) -> float: ...

    def write_output_int(self, index: int, value: int) -> None: ...

    def zero_ft_sensor(self) -> None: ...

    def set_payload(self, mass_kg: float, cog_m: tuple[float, float, float] | None) -> None: ...

    def set_tcp(self, pose: tuple[float, ...]) -> None: ...

    def protective_stop(self, reason: str) -> None: ...

    def report(self, event: str, **fields: object) -> None: ...


class Mailbox:
    """The control script's main loop, one :meth:`step` per controller cycle."""

    def __init__(self, machine: Machine, program: str) -> None:
        self.machine = machine
        self.int_offset, self.float_offset = register_offsets(program)
        self.running = True
        self.error: str | None = None  # why the script stopped on its own, if it did
        self._executing = False
        self._busy: Callable[[], bool] | None = None  # a blocking command: True once done
        self._async_move = False
        self._async_count = 0
        self._async_op = 0
        self.servoing = False
        self.last_command = 0
        self._async_progress(-1)  # reset_async_progress()
        self._signal(READY)

    # --- registers (offset as the script applies it) -----------------------------------

    def _int(self, index: int) -> int:
        return self.machine.read_input_int(index + self.int_offset)

    def _float(self, index: int) -> float:
        return self.machine.read_input_float(index + self.float_offset)

    def _floats(self, start: int, count: int = 6) -> np.ndarray:
        return np.array([self._float(start + i) for i in range(count)])

    def _signal(self, value: int) -> None:
        self.machine.write_output_int(0 + self.int_offset, value)

    def _async_progress(self, value: int) -> None:
        """The script's ``write_async_progress_register`` (output_int_register_2)."""
        self._async_count = 0 if self._async_count >= 127 else self._async_count + 1
        if value == 0:
            self._async_op = 0 if self._async_op >= 127 else self._async_op + 1
        word = self._async_count * 65536 + self._async_op * 16777216
        if value >= 0:
            word += min(value, 32767) + 32768
        self.machine.write_output_int(2 + self.int_offset, word)

    # --- the main loop -----------------------------------------------------------------

    def step(self) -> None:
        """One pass of the script's ``while keep_running`` loop, ending in ``sync()``."""
        if not self.running:
            return
        if self._async_move and not self.machine.motion.moving:
            self._async_move = False
            self._async_progress(-1)
        if self._busy is not None:  # inside a blocking command
            if not self._busy():
                return
            self._busy = None
            self._signal(DONE)
            return
        cmd = self._int(0)
        if cmd in REALTIME:
            self._process(cmd)
            if self.running:
                self._signal(READY)
        elif cmd == 0:
            self._executing = False
            self._signal(READY)
        elif not self._executing:
            self._executing = True
            self._process(cmd)
            if self.running and self._busy is None:
                self._signal(DONE)

    def stop(self) -> None:
        """The program was stopped from outside (dashboard stop, protective stop)."""
        self.running = False
        self.servoing = False
        self._busy = None

    def _fail(self, message: str) -> None:
        self.error = message
        self.machine.report("script_error", message=message)
        self.stop()

    def _process(self, cmd: int) -> None:
        self.last_command = cmd
        name = COMMAND_NAMES.get(cmd)
        if cmd not in SUPPORTED:
            what = f"{name} (id {cmd})" if name else f"id {cmd}"
            known = "unknown to ur-rtde 1.6.5" if name is None else "not emulated"
            self._fail(f"mailbox command {what} is {known}: the control script stopped")
            return
        machine = self.machine
        motion = machine.motion
        if cmd == 11:  # servoJ
            q = self._floats(0)
            try:
                motion.servo(q, self._float(8), self._float(9), self._float(10))
            except ServoLimit as exc:
                machine.protective_stop(f"servoJ: {exc}")
                return
            if not self.servoing:
                self.servoing = True
                machine.report(
                    "servo_started", lookahead_time_s=self._float(9), gain=self._float(10)
                )
        elif cmd == 1:  # moveJ
            self._stop_async_move()
            q, speed, accel = self._floats(0), self._float(6), self._float(7)
            motion.move_to(q, speed, accel)
            if self._int(1) == 1:
                self._async_move = True
                self._async_progress(0)
            else:
                self._busy = lambda: not motion.moving
        elif cmd in (15, 16, 33, 34):  # speedStop, servoStop, stopL, stopJ
            self.servoing = False
            self._stop_async_move()
            motion.stop(self._float(0))
            if cmd in (33, 34) and self._int(1) == 1:
                self._async_move = True
                self._async_progress(0)
            else:
                self._busy = lambda: not motion.moving
        elif cmd == 8:
            machine.zero_ft_sensor()
        elif cmd == 17:
            cog = (self._float(1), self._float(2), self._float(3))
            machine.set_payload(self._float(0), None if not any(cog) else cog)
        elif cmd == 29:
            machine.set_tcp(tuple(self._floats(0).tolist()))
        elif cmd == 31:
            machine.protective_stop("triggerProtectiveStop() from the control script")
        elif cmd == STOP_SCRIPT:
            machine.report("script_stop_requested")
            self.stop()

    def _stop_async_move(self) -> None:
        if self._async_move:
            self._async_move = False
            self._async_progress(-1)
