"""One emulated UR e-Series controller on one address: its servers and its 500 Hz clock.

:class:`UrEmulator` starts the dashboard (29999), RTDE (30004), script (30003, 30002) and
Robotiq URCap (63352) servers on ``host`` and a tick thread that advances the controller
(:class:`~handover.emulator.controller.EmulatedController`) every 2 ms of wall time, then
sends the RTDE data packages. ur-rtde connects to fixed ports, so several emulators at once
need several addresses (on Linux all of 127.0.0.0/8 is loopback).

The clock keeps absolute ticks. A real controller never falls behind; this one can (a
loaded machine, a virtual CPU its host deschedules for 100 ms: ``stall`` in the truth log).
Then the controller's time pauses with it (``paused_ticks``) instead of bursting through the
missed ticks: a client that takes its time from the RTDE timestamp, as the project's backend
does, sees nothing of the emulator's stalls but a late package. Input data packages are
applied by the tick, one per connection and tick in arrival order
(:meth:`RtdeServer.apply_inputs`), so a client's servo targets reach the arm in the order
they were sent. The world inside stays deterministic: each tick is one step of the
simulation.

With ``lockstep`` the clock is the client's instead, while it streams servoJ: one tick per
command received, never before the wall clock's tick (and the wall clock alone again when
it stops, or falls silent for :data:`LOCKSTEP_WAIT_S`). The arm then never meets a late
target either: what a run shows is the controller's behaviour, not the machine's
scheduling (the benchmark against the in-process simulation uses it). Without it a late
client is what it is on a real arm: the servo holds its last target.
"""

from __future__ import annotations

import gc
import logging
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Self

from handover.emulator.controller import EmulatedController, Identity, Injection
from handover.emulator.dashboard import DashboardServer
from handover.emulator.robotiq import RobotiqServer
from handover.emulator.rtde_server import RtdeServer
from handover.emulator.script_server import ScriptServer
from handover.emulator.truth_log import TruthLog
from handover.world.scenario import Scenario, load_scenario, with_seed
from robot.ur_preflight import emulator_scenario

_LOG = logging.getLogger(__name__)
#: A tick this late starts a ``stall`` event in the truth log [s].
STALL_S = 0.02
#: Lockstep: how long to wait for the client's next command before a wall-clock tick [s].
LOCKSTEP_WAIT_S = 0.5
TRUTH_LOG_NAME = "truth.jsonl"


@dataclass(frozen=True)
class EmulatorConfig:
    """What to emulate and where."""

    host: str = "127.0.0.1"
    scenario: str = "cooperative"  # a shipped scenario name or a scenario file
    seed: int | None = None  # override the scenario's seed
    out_dir: Path | None = None  # the truth log goes to out_dir/truth.jsonl (None: no log)
    powered: bool = True  # start powered on with the brakes released (RUNNING)
    remote_control: bool = True
    identity: Identity = field(default_factory=Identity)
    injections: tuple[Injection, ...] = ()
    tool_gripper_pin: int | None = 0  # the tool digital output that drives the gripper too
    tool_gripper_closed_level: bool = True
    #: Lockstep: while a client streams servoJ, advance one tick per command it sends (its
    #: cycle is the clock, never faster than the wall's) instead of on the wall clock alone:
    #: a loaded machine's stalls (the emulator's or the client's) then never reach the arm.
    #: False: the clock waits for no one, as a real controller's (a late client's servo
    #: holds its last target).
    lockstep: bool = True
    #: 1-99: run the emulator's threads (the clock, the sessions) under SCHED_FIFO at this
    #: priority (Linux, CAP_SYS_NICE), so that a loaded machine delays them less; 0: normal.
    realtime_priority: int = 0


class UrEmulator:
    """An emulated controller; use as a context manager (or :meth:`start` / :meth:`close`)."""

    def __init__(self, config: EmulatorConfig | None = None) -> None:
        self.config = config or EmulatorConfig()
        scenario = with_seed(load_scenario(self.config.scenario), self.config.seed)
        out = self.config.out_dir
        self.truth_path = out / TRUTH_LOG_NAME if out is not None else None
        self.log = TruthLog(self.truth_path)
        self.controller = EmulatedController(
            scenario,
            self.log,
            self.config.identity,
            powered=self.config.powered,
            remote_control=self.config.remote_control,
            injections=self.config.injections,
            tool_gripper_pin=self.config.tool_gripper_pin,
            tool_gripper_closed_level=self.config.tool_gripper_closed_level,
        )
        self.controller.on_network_loss = self.network_loss
        self._servers: list[object] = []
        self._rtde: RtdeServer | None = None
        self._robotiq: RobotiqServer | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.paused_ticks = 0  # ticks the controller's time paused for (the emulator was late)
        self.lockstep_ticks = 0  # ticks made on a client's command (lockstep)
        self.late_ticks = 0  # ticks that started more than one period late
        self.max_lateness_s = 0.0

    # --- life cycle --------------------------------------------------------------------

    def start(self) -> Self:
        """Listen on every port and start the clock; OSError if a port is taken."""
        host = self.config.host
        self._realtime()  # before the servers start their threads: they inherit it
        try:
            self._rtde = RtdeServer(self.controller, host)
            self._servers.append(self._rtde)
            self._servers.append(DashboardServer(self.controller, host, self.load))
            self._servers.append(ScriptServer(self.controller, host))
            self._robotiq = RobotiqServer(self.controller, host)
            self._servers.append(self._robotiq)
        except OSError:
            self.close()
            raise
        self._thread = threading.Thread(target=self._run, name="emulator-tick", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the clock and every server; write the clock's figures to the truth log."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
        for server in reversed(self._servers):
            server.stop()  # type: ignore[attr-defined]
        self._servers.clear()
        self.controller.report(
            "emulator_stopped",
            ticks=self.controller.ticks,
            late_ticks=self.late_ticks,
            paused_ticks=self.paused_ticks,
            lockstep_ticks=self.lockstep_ticks,
            max_lateness_s=self.max_lateness_s,
        )
        self.log.close()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _realtime(self) -> None:
        """SCHED_FIFO for this thread and the threads it starts (not for child processes)."""
        if self.config.realtime_priority <= 0:
            return
        try:
            policy = os.SCHED_FIFO | os.SCHED_RESET_ON_FORK
            os.sched_setscheduler(0, policy, os.sched_param(self.config.realtime_priority))
        except (AttributeError, OSError) as exc:  # not Linux, or not permitted
            _LOG.warning("emulator: no real-time priority: %s", exc)

    def _run(self) -> None:
        # Python's collector would walk every object of the set-up (models, modules) in
        # whichever tick allocates when it runs: tens of milliseconds, more in a forked child
        # whose pages it copies. Everything that exists now is left out of it.
        gc.freeze()
        try:
            self._tick_loop()
        finally:
            gc.unfreeze()  # the emulator's objects can be collected once it stops

    def _tick_loop(self) -> None:
        controller = self.controller
        rtde = self._rtde
        period = controller.period_s
        next_tick = time.perf_counter()
        late = False
        while not self._stop.is_set():
            if rtde is not None and self.config.lockstep and self._streaming():
                # The client's servo stream is the clock: a tick per command it sends, not
                # before the wall clock's tick.
                delay = next_tick - time.perf_counter()
                if delay > 0.0:
                    time.sleep(delay)
                if rtde.wait_for_input(LOCKSTEP_WAIT_S):
                    self._step(rtde)
                    self.lockstep_ticks += 1
                    next_tick = max(next_tick + period, time.perf_counter())
                    continue
            self._step(rtde)
            next_tick += period
            delay = next_tick - time.perf_counter()
            if delay > 0.0:
                late = False
                time.sleep(delay)
                continue
            lateness = -delay
            if lateness > period:
                # This process did not run in time (a loaded machine, a descheduled virtual
                # CPU): the controller's time pauses with it instead of bursting to catch up.
                self.late_ticks += 1
                self.max_lateness_s = max(self.max_lateness_s, lateness)
                if lateness > STALL_S and not late:
                    controller.report("stall", lateness_s=lateness)
                late = True
                paused = int(lateness / period)
                self.paused_ticks += paused
                next_tick += paused * period

    def _step(self, rtde: RtdeServer | None) -> None:
        if rtde is not None:
            rtde.apply_inputs()
        self.controller.tick()
        if rtde is not None:
            rtde.publish()

    def _streaming(self) -> bool:
        """A client's control script is servoing (lockstep's condition)."""
        program = self.controller.program
        return program is not None and program.servoing and not self.controller.paused

    # --- operations ----------------------------------------------------------------------

    def load(self, program: str) -> str | None:
        """The dashboard's ``load``: a scenario's program resets the world to it (None),
        else the dashboard's reply saying why not."""
        name = emulator_scenario(program)
        if name is None:
            return f"File not found: {program}"
        try:
            scenario: Scenario = load_scenario(name)
        except Exception as exc:  # a missing or broken scenario file
            return f"File not found: {program} ({exc})"
        c = self.controller
        with c.lock:
            if c.program is not None or c.playing_loaded:
                return "Error while loading program: a program is running, stop it first"
            c.load_scenario(scenario)
            if self._robotiq is not None:
                self._robotiq.gripper.world_loaded()
        self._set_accepting(True)
        return None

    def network_loss(self) -> None:
        """Drop every connection and refuse new ones until the next scenario load."""
        self.controller.report("network_loss")
        self._set_accepting(False)
        for service in self._services():
            service.close_sessions()

    def _set_accepting(self, accepting: bool) -> None:
        for service in self._services():
            service.set_accepting(accepting)

    def _services(self) -> list:
        services = []
        for server in self._servers:
            if hasattr(server, "service"):
                services.append(server.service)
            services.extend(getattr(server, "services", []))
        return services

    def describe(self) -> str:
        """One line: where it listens and what it emulates."""
        s = self.controller.scenario
        version = self.controller.identity.polyscope_version
        log = f"; truth log {self.truth_path}" if self.truth_path else ""
        clock = "lockstep with a servo stream" if self.config.lockstep else "free-running"
        return (
            f"UR e-Series controller emulator (PolyScope {version}) on {self.config.host}: "
            f"dashboard 29999, RTDE 30004, script 30003/30002, Robotiq 63352; scenario "
            f"{s.name} (seed {s.seed}); clock {clock}{log}"
        )
