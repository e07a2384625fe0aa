"""The handover state chart (python-statemachine ``StateChart``).

The chart decides; it neither senses nor moves. :class:`behaviors.controller.HandoverController`
turns each cycle's readings into the few events below (only when something changes) and sends
them with :meth:`HandoverChart.send_at`, which stamps the loop's clock. The chart's actions
leave their commands on the chart (desired gripper state, motion commands, load changes, a
re-zero request, a deadline) for the controller to hand to the loop. Timeouts are deadlines on
the loop's clock: the chart arms one per state, the controller sends its event once the clock
passes it (python-statemachine's ``contrib.timeout`` uses wall-clock threads: not used).

An exception in any action enters its target and then ``error.execution``, which the chart
routes to ``fault`` like every other fault. ``fault`` holds the object, stops the arm and never
opens the gripper. ``stop_requested`` (with its ``reason``) is the one safe stop, accepted in
every operating state: the arm brakes and holds in ``stopped``, the gripper command stays what
it was (closed on a held object; open in a release already under way). docs/chart.md
describes every state and event.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from statemachine import State, StateChart

from behaviors.commands import (
    Hold,
    LoadChange,
    MotionCommand,
    MoveTo,
    Outcome,
    PositionBase,
    Resume,
    Stop,
)
from behaviors.config import ControllerConfig
from behaviors.release_gate import GateVerdict
from behaviors.states import BEFORE_RETREAT, BEFORE_TRANSPORT, ChartState


@dataclass(frozen=True, slots=True)
class Deadline:
    """Send ``event`` once the loop's clock reaches ``t_s`` [s], if still in ``state``."""

    state: ChartState
    event: str
    t_s: float


def _position(values: Any, name: str) -> PositionBase:
    p = np.asarray(values, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"{name}: expected 3 finite coordinates [m], got {values!r}")
    return (float(p[0]), float(p[1]), float(p[2]))


class HandoverChart(StateChart):
    """Robot-to-human handover: pick, carry, present, release on the person's grab, retreat."""

    class operating(State.Compound):
        idle = State(initial=True)
        acquire = State()
        transport = State()
        transport_paused = State()
        present = State()
        approach = State()
        engaged = State()
        grab_lapsed = State()
        slipping = State()
        releasing = State()
        verify = State()
        regrasp = State()
        retreat = State()
        retreat_paused = State()

    done = State(final=True)
    safe_hold = State(final=True)
    stopped = State(final=True)
    fault = State(final=True)

    start = operating.idle.to(operating.acquire)
    object_held = operating.acquire.to(operating.transport, on="carry_object")
    acquire_timeout = operating.acquire.to(fault)
    bump = (
        operating.transport.to(safe_hold, cond="bump_limit_reached")
        | operating.transport.to(operating.transport_paused, on="pause_motion")
        | operating.retreat.to(safe_hold, cond="bump_limit_reached")
        | operating.retreat.to(operating.retreat_paused, on="pause_motion")
    )
    contact_cleared = operating.transport_paused.to(
        operating.transport, on="resume_motion"
    ) | operating.retreat_paused.to(operating.retreat, on="resume_motion")
    pause_timeout = operating.transport_paused.to(safe_hold) | operating.retreat_paused.to(
        safe_hold
    )
    arrived = (
        operating.transport.to(operating.present)
        | operating.approach.to(operating.present)
        | operating.retreat.to(done)
    )
    tap = operating.present.to(operating.approach, cond="cue_allowed", on="move_closer")
    grab = (
        operating.present.to(operating.engaged)
        | operating.approach.to(operating.engaged, on="stop_arm")
        | operating.grab_lapsed.to(operating.engaged)
        | operating.slipping.to(operating.engaged)
    )
    grab_ended = operating.engaged.to(operating.grab_lapsed) | operating.releasing.to(
        operating.verify
    )
    slip = operating.grab_lapsed.to(operating.slipping)
    touch = operating.grab_lapsed.to(operating.slipping)
    grace_elapsed = operating.grab_lapsed.to(operating.present)
    contact_ended = operating.slipping.to(operating.present)
    present_timeout = operating.present.to(
        operating.retreat, on="keep_object"
    ) | operating.approach.to(operating.retreat, on="keep_object")
    release = operating.engaged.to(operating.releasing, cond="gate_allows")
    gripper_opened = operating.releasing.to(operating.verify)
    release_timeout = operating.releasing.to(operating.verify)
    load_left = operating.verify.to(operating.retreat, on="object_given")
    load_remains = operating.verify.to(operating.regrasp)
    gripper_closed = operating.regrasp.to(operating.present)
    regrasp_timeout = operating.regrasp.to(fault)
    stop_requested = operating.to(stopped)
    fault_detected = operating.to(fault)
    error_execution = operating.to(fault)

    def __init__(
        self,
        config: ControllerConfig,
        home_position_m: Any,
        handover_position_m: Any,
    ) -> None:
        self.config = config
        self.home_position_m = _position(home_position_m, "home_position_m")
        self.handover_position_m = _position(handover_position_m, "handover_position_m")
        self.now_s = 0.0
        self.gripper_cmd_closed = False
        self.motions: list[MotionCommand] = []
        self.load_change: LoadChange | None = None
        self._rezero_pending = False
        self.deadline: Deadline | None = None
        self.bumps = 0
        self.cues = 0
        self.object_released = False
        self.outcome: Outcome | None = None
        self.fault_reason: str | None = None
        self.stop_reason: str | None = None
        self._present_deadline_s = 0.0
        super().__init__()

    # -- the controller's side ---------------------------------------------------------------

    def send_at(self, event: str, t_s: float, **kwargs: Any) -> None:
        """Send ``event`` at loop time ``t_s`` [s]; keyword arguments reach guards and actions."""
        self.now_s = t_s
        self.send(event, **kwargs)

    @property
    def state_id(self) -> ChartState:
        """The active leaf state (``ChartState.PRESENT``, ...; equal to its id)."""
        for state in self.configuration:
            if state.is_atomic:
                return ChartState(state.id)
        raise RuntimeError("the chart has no active leaf state")

    @property
    def rezero_pending(self) -> bool:
        """Entering ``present`` asks for a re-zero of the sensor bias, once nothing touches."""
        return self._rezero_pending

    def take_rezero(self) -> bool:
        """Hand the pending re-zero request over (the caller re-zeroes now); True if there was
        one. The request is cleared: one re-zero per entry into ``present``."""
        pending, self._rezero_pending = self._rezero_pending, False
        return pending

    def goals_ahead(self, state: ChartState) -> tuple[PositionBase, ...]:
        """The flange positions [m, base frame] that the way on from ``state`` (the active
        leaf state) will move to and that are known now: the handover pose before transport,
        home from the handover pose on (a cue's target is not: it follows the tap). The loop
        plans their IK ahead."""
        if state in BEFORE_TRANSPORT:
            return (self.handover_position_m,)
        if state in BEFORE_RETREAT:
            return (self.home_position_m,)
        return ()

    def take_commands(self) -> tuple[tuple[MotionCommand, ...], LoadChange | None]:
        """Return and clear the motion commands and load change issued since the last call."""
        motions, load = tuple(self.motions), self.load_change
        self.motions.clear()
        self.load_change = None
        return motions, load

    # -- guards (pure: they read the chart and the event's arguments) -------------------------

    def bump_limit_reached(self) -> bool:
        return self.bumps + 1 >= self.config.bump.max_bumps

    def cue_allowed(self) -> bool:
        return self.cues < self.config.cue.max_cues

    def gate_allows(self, verdict: GateVerdict | None = None) -> bool:
        return verdict is not None and verdict.release

    # -- transition actions ------------------------------------------------------------------

    def carry_object(self) -> None:
        self.load_change = "with_object"
        self.bumps = 0
        self.motions.append(MoveTo(self.handover_position_m, "transport"))

    def pause_motion(self) -> None:
        self.bumps += 1
        self.motions.append(Hold(f"bump {self.bumps}"))

    def resume_motion(self) -> None:
        self.motions.append(Resume("contact ended"))

    def move_closer(self, cue_direction_xy: Any = None) -> None:
        d = np.asarray(cue_direction_xy, dtype=float)
        norm = float(np.hypot(d[0], d[1]))
        if d.shape != (2,) or not np.isfinite(norm) or norm < 1e-9:
            raise ValueError(f"cue_direction_xy: expected a non-zero (x, y), got {d.tolist()}")
        step = self.config.cue.step_m / norm
        x, y, z = self.handover_position_m
        self.handover_position_m = (x + step * float(d[0]), y + step * float(d[1]), z)
        self.cues += 1
        self.motions.append(MoveTo(self.handover_position_m, f"come closer (cue {self.cues})"))

    def stop_arm(self) -> None:
        self.motions.append(Stop("grabbed while moving closer"))

    def keep_object(self) -> None:
        self.outcome = "kept"
        self._start_retreat("no grab within the present timeout")

    def object_given(self) -> None:
        self.object_released = True
        self.load_change = "gripper_only"
        self._start_retreat("object handed over")

    def _start_retreat(self, reason: str) -> None:
        self.bumps = 0
        self.motions.append(MoveTo(self.home_position_m, f"retreat: {reason}"))

    def _arm(self, state: ChartState, event: str, duration_s: float) -> None:
        self.deadline = Deadline(state, event, self.now_s + duration_s)

    # -- state entry actions -------------------------------------------------------------------

    def on_enter_acquire(self) -> None:
        self.gripper_cmd_closed = True
        self._arm(ChartState.ACQUIRE, "acquire_timeout", self.config.timeouts.acquire_s)

    def on_enter_present(self, source: State | None = None) -> None:
        # Cues move the pose but do not restart the person's time to grab.
        if source is None or source.id != ChartState.APPROACH:
            self._present_deadline_s = self.now_s + self.config.timeouts.present_s
        self.deadline = Deadline(ChartState.PRESENT, "present_timeout", self._present_deadline_s)
        self._rezero_pending = True

    def on_enter_approach(self) -> None:
        self.deadline = Deadline(ChartState.APPROACH, "present_timeout", self._present_deadline_s)

    def on_enter_grab_lapsed(self) -> None:
        self._arm(ChartState.GRAB_LAPSED, "grace_elapsed", self.config.gestures.grace_s)

    def on_enter_releasing(self) -> None:
        self.gripper_cmd_closed = False
        self._arm(ChartState.RELEASING, "release_timeout", self.config.timeouts.release_s)

    def on_enter_verify(self) -> None:
        self._arm(ChartState.VERIFY, "load_remains", self.config.timeouts.verify_s)

    def on_enter_transport_paused(self) -> None:
        self._arm(ChartState.TRANSPORT_PAUSED, "pause_timeout", self.config.timeouts.paused_s)

    def on_enter_retreat_paused(self) -> None:
        self._arm(ChartState.RETREAT_PAUSED, "pause_timeout", self.config.timeouts.paused_s)

    def on_enter_regrasp(self) -> None:
        self.gripper_cmd_closed = True
        self._arm(ChartState.REGRASP, "regrasp_timeout", self.config.timeouts.regrasp_s)

    def on_enter_done(self) -> None:
        self.outcome = "released" if self.object_released else "kept"

    def on_enter_safe_hold(self, event: Any = None) -> None:
        # Stopped and holding whatever it holds: after a handover the gripper is empty.
        self.outcome = "released" if self.object_released else "kept"
        why = "contact did not clear" if str(event) == "pause_timeout" else "too many bumps"
        self.motions.append(Stop(f"safe hold: {why}"))

    def on_enter_stopped(self, reason: Any = None) -> None:
        # The gripper command stays: closed on a held object (acquire to regrasp, a kept
        # retreat), open in a release under way (releasing, verify) or after a handover.
        self.deadline = None
        self.outcome = "released" if self.object_released else "kept"
        self.stop_reason = str(reason) if reason is not None else "stop requested"
        self.motions.append(Stop(f"stop: {self.stop_reason}"))

    def on_enter_fault(
        self, event: Any = None, reason: Any = None, error: BaseException | None = None
    ) -> None:
        # Never opens: the gripper closes on (or keeps) the object unless it was handed over.
        if not self.object_released:
            self.gripper_cmd_closed = True
        self.deadline = None
        self.outcome = "fault"
        if error is not None:
            self.fault_reason = f"exception: {error!r}"
        elif reason is not None:
            self.fault_reason = str(reason)
        else:
            self.fault_reason = str(event)
        self.motions.append(Stop(f"fault: {self.fault_reason}"))
