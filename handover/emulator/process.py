"""An emulator in a child process, for programs that also hold ur-rtde clients.

ur-rtde's interface constructors keep Python's GIL while they wait for the controller's
answers, so an emulator running in threads of the same process would never answer them:
the client and the emulator must be separate processes. :class:`EmulatorProcess` starts one
(forked where the platform allows, so the child reuses the modules already imported and is
up in a fraction of a second), waits until it listens, and talks to it over a pipe:
:meth:`snapshot` returns what the emulated controller holds (for comparing with what a
client read), :meth:`call` runs one of the controller's operations (a protective stop, a
scenario load). :meth:`close` stops it; it is also stopped when the parent goes away.
"""

from __future__ import annotations

import multiprocessing
import threading
from multiprocessing.connection import Connection
from types import TracebackType
from typing import Any, Self

from handover.emulator.emulator import EmulatorConfig, UrEmulator

#: How long the child may take to listen [s].
START_TIMEOUT_S = 60.0


def _snapshot(emulator: UrEmulator) -> dict[str, Any]:
    c = emulator.controller
    with c.lock:
        state = c.world.state()
        truth = c.world.sim.truth
        return {
            "timestamp": c.timestamp_s,
            "t_world": c.world.t_s,
            "scenario": c.scenario.name,
            "q": state.q_rad.tolist(),
            "dq": state.dq_rad_s.tolist(),
            "target_q": c.motion.target_rad.tolist(),
            "ft_raw_wrench": list(state.wrench_sensor),
            "gripper": state.gripper.value,
            "gripper_closed_cmd": c.world.gripper_closed_cmd,
            "object_attached": truth.object_attached,
            "object_taken": truth.object_taken,
            "robot_mode": c.robot_mode,
            "safety_mode": c.safety_mode,
            "runtime_state": c.runtime_state,
            "program_running": c.program is not None,
            "payload_kg": c.payload_kg,
            "payload_cog_m": list(c.payload_cog_m),
            "ft_zero": c.ft_zero.tolist(),
            "tool_do": c.tool_do,
            "errors": list(c.errors),
            "protective_stop_reason": c.protective_stop_reason,
            "phase_start_s": dict(c.world.phase_start_s),
            "late_ticks": emulator.late_ticks,
            "paused_ticks": emulator.paused_ticks,
        }


def _child(config: EmulatorConfig, conn: Connection) -> None:
    try:
        emulator = UrEmulator(config).start()
    except Exception as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", emulator.describe()))
    try:
        while True:
            try:
                request = conn.recv()
            except EOFError:  # the parent is gone
                return
            kind = request[0]
            if kind == "stop":
                return
            try:
                if kind == "snapshot":
                    conn.send(("ok", _snapshot(emulator)))
                elif kind == "call":
                    _, name, args = request
                    target = emulator if hasattr(emulator, name) else emulator.controller
                    conn.send(("ok", getattr(target, name)(*args)))
                else:
                    conn.send(("error", f"unknown request {kind!r}"))
            except Exception as exc:
                conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        emulator.close()


class EmulatorError(RuntimeError):
    """The child emulator failed to start or to answer."""


class EmulatorProcess:
    """A :class:`UrEmulator` in a child process; a context manager."""

    def __init__(self, config: EmulatorConfig | None = None) -> None:
        self.config = config or EmulatorConfig()
        methods = multiprocessing.get_all_start_methods()
        self._context: Any = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
        self._conn: Connection | None = None
        self._process: Any = None
        self._lock = threading.Lock()
        self.description = ""

    def start(self, timeout_s: float = START_TIMEOUT_S) -> Self:
        parent, child = self._context.Pipe()
        self._process = self._context.Process(
            target=_child, args=(self.config, child), name="ur-emulator", daemon=True
        )
        self._process.start()
        child.close()
        self._conn = parent
        if not parent.poll(timeout_s):
            self.close()
            raise EmulatorError(f"the emulator on {self.config.host} did not start in time")
        status, detail = parent.recv()
        if status != "ready":
            self.close()
            raise EmulatorError(f"the emulator on {self.config.host} failed: {detail}")
        self.description = str(detail)
        return self

    def _request(self, *request: object, timeout_s: float = 10.0) -> Any:
        with self._lock:
            if self._conn is None:
                raise EmulatorError("the emulator is not running")
            self._conn.send(request)
            if not self._conn.poll(timeout_s):
                raise EmulatorError(f"the emulator did not answer {request[0]!r}")
            status, value = self._conn.recv()
        if status != "ok":
            raise EmulatorError(str(value))
        return value

    def snapshot(self) -> dict[str, Any]:
        """The emulated controller's state now (joints, payload, modes, errors, ...)."""
        return dict(self._request("snapshot"))

    def call(self, name: str, *args: object) -> Any:
        """Run the emulator's (or its controller's) method ``name`` with ``args``."""
        return self._request("call", name, args)

    @property
    def alive(self) -> bool:
        return self._process is not None and self._process.is_alive()

    def kill(self) -> None:
        """End the child at once, without closing its connections cleanly."""
        if self._process is not None:
            self._process.kill()
            self._process.join(5.0)

    def close(self, timeout_s: float = 10.0) -> None:
        """Stop the child (its truth log is complete afterwards)."""
        if self._conn is not None:
            try:
                self._conn.send(("stop",))
            except (OSError, ValueError):
                pass
        if self._process is not None:
            self._process.join(timeout_s)
            if self._process.is_alive():
                self._process.kill()
                self._process.join(5.0)
            self._process = None
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
