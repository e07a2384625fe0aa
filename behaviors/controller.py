"""The handover controller the loop calls once per cycle: readings in, commands out.

:class:`HandoverController` wraps :class:`behaviors.chart.HandoverChart`. Each cycle the loop
builds a :class:`ControllerInputs` (plain numbers and arrays: the loop's clock, this cycle's
gesture events, the compensated force, the held-mass estimate, the gripper and motion status,
the raw reading for the fault rules) and calls :meth:`HandoverController.step`, which returns
:class:`ControllerOutputs` (desired gripper state, motion commands to apply in order, a bias
re-zero request, a payload change, the state, the outcome, the gate's verdict).

The controller turns continuous readings into the chart's events and sends one only when
something changes and the active state accepts it, and at most one per cycle: a ``send`` is
python-statemachine's whole engine, 0.3-0.5 ms of a 2 ms cycle, so an event that finds the
chart already moved on this cycle waits for the next cycle, in order (docs/realtime.md).
Faults and the safe stop are never held back. Safety rules run first every cycle. Any
exception, in the chart's actions or here, ends in the fault state: the gripper is never
opened on a fault.

The safe stop: :meth:`HandoverController.request_stop` (with a reason) takes the chart to
``stopped`` at the next step, from any operating state: the arm brakes and holds, the
gripper command stays as it was. ``overrun_cycles_max`` late cycles in a row request it too.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from behaviors.chart import HandoverChart
from behaviors.commands import LoadChange, MotionCommand, Outcome, Stop
from behaviors.config import ControllerConfig
from behaviors.gate_trackers import DwellTracker, LiftRise, OnsetLift, StepGuard
from behaviors.release_gate import (
    GateVerdict,
    away_direction_xy,
    carried_force_n,
    carried_limit_n,
    gate_step,
    load_share,
    pull_force_n,
)
from behaviors.safety import SafetyMonitor
from behaviors.states import MOVING, PAUSED, ChartState
from perception.gestures import Gesture, GestureEvent

_ONSET_EVENTS = {Gesture.GRAB: "grab", Gesture.SLIP: "slip", Gesture.TOUCH: "touch"}
#: Accepted by every operating state (transitions from ``operating``), and never held back.
_ALWAYS = frozenset({"fault_detected", "stop_requested"})
#: Clock arithmetic slack [s]: a duration within 1 ns of its limit has reached it.
_EPS_S = 1e-9

#: The held-mass estimate's low-pass gain per cycle that the sensor-step guard copies: the
#: loop's estimator (a 10 ms time constant at 500 Hz) unless the loop sets its own
#: (:meth:`HandoverController.match_held_mass_filter`).
HELD_MASS_GAIN = 0.2


def _accepting_states() -> dict[str, frozenset[str]]:
    """Map each chart event to the states that have a transition for it (the leaf states'
    ids equal their :class:`ChartState`)."""
    accepts: dict[str, set[str]] = {}
    for state in HandoverChart.states_map.values():
        for transition in state.transitions:
            for event in transition.events:
                accepts.setdefault(str(event), set()).add(str(state.id))
    return {event: frozenset(states) for event, states in accepts.items()}


_ACCEPTS = _accepting_states()


class ControllerInputs(NamedTuple):
    """One cycle's readings, as plain data (a NamedTuple: immutable, and built every 2 ms
    five times cheaper than a frozen dataclass).

    ``t_s`` [s]: the loop's clock. ``wrench_raw_sensor`` (6,) [N, Nm]: the uncompensated wrist
    reading, sensor frame (for the NaN/frozen/saturation rules). ``force_contact_base_n`` (3,)
    [N]: the compensated contact force the environment exerts on the tool, base frame.
    ``held_mass_kg``: the estimate of what the gripper carries beyond itself.
    ``gripper_is_closed`` / ``gripper_is_open``: the gripper reports (measures) fully closed /
    fully open.
    ``motion_done``: the trajectory has reached its goal (or is at rest after a hold), as of
    the commands returned by the previous step. ``flange_position_base_m`` (3,) [m].
    ``events``: the detector's gesture events new this cycle, in order; ``active_gesture``:
    its current state. ``expected_mass_kg``: the identified payload mass, or None to learn it
    at acquire. ``cycle_overrun``: the previous cycle missed its deadline.
    """

    t_s: float
    wrench_raw_sensor: np.ndarray
    force_contact_base_n: np.ndarray
    held_mass_kg: float
    gripper_is_closed: bool
    gripper_is_open: bool
    motion_done: bool
    flange_position_base_m: np.ndarray
    events: tuple[GestureEvent, ...] = ()
    active_gesture: Gesture = Gesture.NO_CONTACT
    expected_mass_kg: float | None = None
    cycle_overrun: bool = False


class ControllerOutputs(NamedTuple):
    """What the loop applies this cycle and logs (immutable, like :class:`ControllerInputs`).

    ``gripper_cmd_closed``: the gripper command, True to close (hold it every cycle).
    ``motions``: commands new this cycle, to apply in order (usually none). The sensing
    requests: ``rezero_bias``, re-zero the sensor bias now (nothing touches, arm still);
    ``load_changed``, the payload the compensation should use from now on, on the cycle it
    changes. ``state``: the chart's leaf state.
    ``outcome``: set once the episode has an outcome; ``done``: a final state is reached.
    ``gate``: the release gate's verdict while engaged. ``events_sent``: the chart events of
    this cycle. ``expected_mass_kg``: the payload mass the load share uses [kg].
    ``stop_reason``: why the chart stopped (``stopped``), else None.
    """

    t_s: float
    state: ChartState
    gripper_cmd_closed: bool
    motions: tuple[MotionCommand, ...]
    rezero_bias: bool
    load_changed: LoadChange | None
    outcome: Outcome | None
    done: bool
    gate: GateVerdict | None
    fault_reason: str | None
    expected_mass_kg: float | None
    events_sent: tuple[str, ...]
    stop_reason: str | None = None

    @property
    def motion(self) -> MotionCommand | None:
        """The last motion command of this cycle, or None."""
        return self.motions[-1] if self.motions else None


#: What a state's watcher returns: the gate's verdict (engaged only) and a re-zero request.
_Watch = tuple[GateVerdict | None, bool]
_NOTHING: _Watch = (None, False)
_REZERO: _Watch = (None, True)
#: A state's watcher: (inputs, contact force (3,) base [N], its norm [N], held mass [kg], t [s]).
_Watcher = Callable[[ControllerInputs, np.ndarray, float, float, float], _Watch]


class HandoverController:
    """Drives one handover episode: call :meth:`step` every cycle with that cycle's inputs.

    ``home_position_m``: where the object is picked and the arm retreats to;
    ``handover_position_m``: where it is presented (both flange positions, base frame [m]).
    The first step starts the episode (idle -> acquire).
    """

    def __init__(
        self,
        config: ControllerConfig,
        home_position_m: Any,
        handover_position_m: Any,
    ) -> None:
        self.config = config
        self.chart = HandoverChart(config, home_position_m, handover_position_m)
        self._safety = SafetyMonitor(config.safety)
        self._dwell = DwellTracker()
        self._onset_lift = OnsetLift()
        self._lift_rise = LiftRise()
        self._steps = StepGuard(
            config.gate.sensor_step_k, config.gate.sensor_step_min_n, gain=HELD_MASS_GAIN
        )
        self._contact_lapsed = True  # no contact since the onset lift was taken: take a new one
        self._step_index = 0
        self._state_id = self.chart.state_id  # cached: the chart changes only in _send
        self._watcher_of = self._watchers()
        self._watcher = self._watcher_of.get(self._state_id)  # the active state's, cached too
        self._goals_ahead = self.chart.goals_ahead(self._state_id)  # cached (same tuple)
        self._motion_step = -1
        self._entered_s = 0.0
        self._entered_step = 0
        self._started = False
        self._last_contact_s = -math.inf
        self._force_above_bump = False
        self._gesture_contact = False
        self._tap_peak_xy: np.ndarray | None = None
        self._acquire_since_s: float | None = None
        self._verify_open_s: float | None = None  # when verify first saw the gripper open
        self._acquire_mass_sum = 0.0
        self._acquire_samples = 0
        self._learned_mass_kg: float | None = None
        self._expected_mass_kg: float | None = None
        self._latched_fault: str | None = None
        self._latched_step = -1
        self._sent: list[str] = []
        #: Events held back to a later cycle (one send per cycle), oldest first.
        self._held_back: list[tuple[str, dict[str, Any]]] = []
        self._stop_request: str | None = None
        self._late_cycles = 0

    @property
    def state(self) -> ChartState:
        """The chart's active leaf state (``fault`` once a fault is latched outside it)."""
        return ChartState.FAULT if self._latched_fault is not None else self._state_id

    def step(self, inputs: ControllerInputs) -> ControllerOutputs:
        """Return this cycle's commands for ``inputs`` (one call per control cycle)."""
        self._sent = []
        gate: GateVerdict | None = None
        rezero = False
        if not self.chart.is_terminated and self._latched_fault is None:
            try:
                gate, rezero = self._cycle(inputs)
            except Exception as exc:  # any failure here is a fault, never a release
                self._fault(inputs.t_s, f"exception: {exc!r}")
                gate, rezero = None, False
        chart = self.chart
        # Most cycles leave nothing to take (and the chart's every attribute write is costly).
        motions: tuple[MotionCommand, ...] = ()
        load: LoadChange | None = None
        if chart.motions or chart.load_change is not None:
            motions, load = chart.take_commands()
        if self._latched_fault is not None and self._step_index == self._latched_step:
            motions = (*motions, Stop(f"fault: {self._latched_fault}"))
        if motions:
            self._motion_step = self._step_index
        self._step_index += 1
        faulted = self._latched_fault is not None
        return ControllerOutputs(
            t_s=inputs.t_s,
            state=self.state,
            gripper_cmd_closed=self.chart.gripper_cmd_closed or (faulted and not self._released),
            motions=motions,
            rezero_bias=rezero,
            load_changed=load,
            outcome="fault" if faulted else self.chart.outcome,
            done=faulted or bool(self.chart.is_terminated),
            gate=gate,
            fault_reason=self._latched_fault or self.chart.fault_reason,
            expected_mass_kg=self._expected_mass_kg,
            events_sent=tuple(self._sent),
            stop_reason=self.chart.stop_reason,
        )

    def request_stop(self, reason: str) -> None:
        """Ask for the safe stop: the next :meth:`step` sends ``stop_requested`` (unless a fault
        fires on that cycle, or the chart has already ended). The arm brakes on a Ruckig stop
        and holds; the gripper command stays (closed on a held object, open in a release
        already under way). The first reason asked for is the one recorded. Only sets a flag,
        so it may be called from a signal handler or another thread."""
        if self._stop_request is None:
            self._stop_request = str(reason)

    def goals_ahead(self) -> tuple[tuple[float, float, float], ...]:
        """The flange positions [m, base frame] the chart will move to next and knows now
        (:meth:`behaviors.chart.HandoverChart.goals_ahead`), for planning ahead."""
        if self._latched_fault is not None:
            return ()
        return self._goals_ahead

    def fault(self, t_s: float, reason: str) -> None:
        """Enter the fault state for a failure found outside the controller (an exception in
        the loop, a motion error). The gripper is never opened by it."""
        if self._latched_fault is None and not self.chart.is_terminated:
            self._fault(float(t_s), reason)

    def match_held_mass_filter(self, gain: float) -> None:
        """The loop low-passes the held-mass estimate with this per-cycle gain (first order):
        the sensor-step guard filters its lift correction the same way."""
        self._steps.gain = float(gain)

    # -- one cycle ---------------------------------------------------------------------------

    def _cycle(self, inp: ControllerInputs) -> _Watch:
        t = float(inp.t_s)
        if not math.isfinite(t):
            raise ValueError(f"t_s must be finite, got {inp.t_s!r}")
        raw = np.asarray(inp.wrench_raw_sensor, dtype=float).reshape(6)
        force = np.asarray(inp.force_contact_base_n, dtype=float).reshape(3)
        held = float(inp.held_mass_kg)
        fault = self._safety.update(raw, force, held)
        if fault is not None:
            self._fault(t, str(fault))
            return _NOTHING
        self._late_cycles = self._late_cycles + 1 if inp.cycle_overrun else 0
        if self._late_cycles >= self.config.safety.overrun_cycles_max:
            self.request_stop(f"overrun: {self._late_cycles} late cycles in a row")
        if self._stop_request is not None:
            self._send("stop_requested", t, reason=self._stop_request)
            return _NOTHING
        while self._held_back and not self._sent:  # the oldest held-back event that still fits
            name, kwargs = self._held_back.pop(0)
            self._send(name, t, **kwargs)
        contact_now = inp.active_gesture.is_contact
        self._steps.update(float(force[0]), float(force[1]), float(force[2]), contact_now)
        if not self._started:
            self._started = True
            self._send("start", t)
        if inp.expected_mass_kg is not None:
            self._expected_mass_kg = float(inp.expected_mass_kg)
        else:
            self._expected_mass_kg = self._learned_mass_kg

        force_norm = math.hypot(force[0], force[1], force[2])
        if inp.active_gesture.is_contact or force_norm >= self.config.bump.clear_force_n:
            self._last_contact_s = t
        if self._tap_peak_xy is not None:
            self._track_tap(force)
        for event in inp.events:
            self._gesture_event(event, inp, force, t)

        above = force_norm >= self.config.bump.force_n
        if above and not self._force_above_bump:
            self._send("bump", t)
        self._force_above_bump = above
        contact = inp.active_gesture.is_contact
        if self._gesture_contact and not contact:
            self._send("contact_ended", t)
        self._gesture_contact = contact
        if not contact:
            self._contact_lapsed = True

        watcher = self._watcher
        gate, rezero = _NOTHING if watcher is None else watcher(inp, force, force_norm, held, t)
        deadline = self.chart.deadline
        if deadline is not None and deadline.state == self._state_id and t >= deadline.t_s - _EPS_S:
            self._send(deadline.event, t)
        return gate, rezero

    def _gesture_event(
        self, event: GestureEvent, inp: ControllerInputs, force: np.ndarray, t: float
    ) -> None:
        gesture = event.gesture
        if event.kind == "onset":
            if gesture.is_contact and not event.revision:
                self._send("bump", t)  # a new contact, not a revised guess of the same one
            name = _ONSET_EVENTS.get(gesture)
            if name is not None:
                self._send(name, t)
            if gesture is Gesture.TAP:
                self._tap_peak_xy = np.zeros(2)
                self._track_tap(force)
            return
        if gesture is Gesture.GRAB:
            self._send("grab_ended", t)
        elif gesture is Gesture.TAP:
            # A tap is a cue once it has ended as a tap; a tap revised into a touch is not.
            if self._tap_peak_xy is not None:
                self._track_tap(force)
            peak, self._tap_peak_xy = self._tap_peak_xy, None
            if not event.revision:
                direction = self._cue_direction(peak, inp)
                if direction is not None:
                    self._send("tap", t, cue_direction_xy=direction)

    def _track_tap(self, force: np.ndarray) -> None:
        assert self._tap_peak_xy is not None
        if math.hypot(force[0], force[1]) > math.hypot(*self._tap_peak_xy):
            self._tap_peak_xy = force[:2].copy()

    def _cue_direction(
        self, peak_xy: np.ndarray | None, inp: ControllerInputs
    ) -> tuple[float, float] | None:
        """Unit (x, y) towards where the tap came from: against the force the tap applied."""
        if peak_xy is not None:
            norm = math.hypot(peak_xy[0], peak_xy[1])
            if norm >= self.config.cue.min_force_n:
                return (-float(peak_xy[0]) / norm, -float(peak_xy[1]) / norm)
        away = away_direction_xy(inp.flange_position_base_m, self.config.person_direction_xy)
        return None if away is None else (float(away[0]), float(away[1]))

    def _watchers(self) -> dict[ChartState, _Watcher]:
        """The active state's watcher, by state: it turns the state's continuous condition
        into the state's event. States without one wait for gesture events or deadlines."""
        watchers: dict[ChartState, _Watcher] = {
            ChartState.ACQUIRE: self._watch_acquire,
            ChartState.PRESENT: self._watch_present,
            ChartState.ENGAGED: self._watch_gate,
            ChartState.RELEASING: self._watch_releasing,
            ChartState.VERIFY: self._watch_verify,
            ChartState.REGRASP: self._watch_regrasp,
        }
        watchers.update(dict.fromkeys(MOVING, self._watch_arrival))
        watchers.update(dict.fromkeys(PAUSED, self._watch_pause))
        return watchers

    def _watch_arrival(
        self, inp: ControllerInputs, force: np.ndarray, force_norm: float, held: float, t: float
    ) -> _Watch:
        if inp.motion_done and self._step_index > self._motion_step:
            self._send("arrived", t)
        return _NOTHING

    def _watch_pause(
        self, inp: ControllerInputs, force: np.ndarray, force_norm: float, held: float, t: float
    ) -> _Watch:
        if t - self._last_contact_s >= self.config.bump.clear_s - _EPS_S:
            self._send("contact_cleared", t)
        return _NOTHING

    def _watch_present(
        self, inp: ControllerInputs, force: np.ndarray, force_norm: float, held: float, t: float
    ) -> _Watch:
        if inp.active_gesture is Gesture.GRAB:
            # Still grabbing on return (after a regrasp):
            # no new onset will come, so the detector's state engages.
            self._send("grab", t)
            return _NOTHING
        cfg = self.config.present
        if (
            self.chart.rezero_pending
            and t - self._entered_s >= cfg.rezero_settle_s - _EPS_S
            and not inp.active_gesture.is_contact
            and force_norm <= cfg.rezero_max_force_n
            and self.chart.take_rezero()
        ):
            return _REZERO
        return _NOTHING

    def _watch_releasing(
        self, inp: ControllerInputs, force: np.ndarray, force_norm: float, held: float, t: float
    ) -> _Watch:
        if inp.gripper_is_open and self._step_index > self._entered_step:
            self._send("gripper_opened", t)  # a reading that reflects the open command
        return _NOTHING

    def _watch_regrasp(
        self, inp: ControllerInputs, force: np.ndarray, force_norm: float, held: float, t: float
    ) -> _Watch:
        if inp.gripper_is_closed and self._step_index > self._entered_step:
            self._send("gripper_closed", t)  # a reading that reflects the close command
        return _NOTHING

    def _watch_acquire(
        self, inp: ControllerInputs, force: np.ndarray, force_norm: float, held: float, t: float
    ) -> _Watch:
        cfg = self.config.acquire
        given = inp.expected_mass_kg
        plausible = held >= cfg.min_mass_kg and (
            given is None or abs(held - given) <= cfg.mass_tolerance * given
        )
        if not (inp.gripper_is_closed and plausible):
            self._acquire_since_s = None
            return _NOTHING
        if self._acquire_since_s is None:
            self._acquire_since_s = t
            self._acquire_mass_sum = 0.0
            self._acquire_samples = 0
        # The first settle_s lets the estimate's filter settle on the new load; the mass is
        # the mean over the second settle_s (averaging the rise would under-estimate it).
        if t - self._acquire_since_s < cfg.settle_s - _EPS_S:
            return _NOTHING
        self._acquire_mass_sum += held
        self._acquire_samples += 1
        if t - self._acquire_since_s >= 2.0 * cfg.settle_s - _EPS_S:
            self._learned_mass_kg = self._acquire_mass_sum / self._acquire_samples
            if given is None:
                self._expected_mass_kg = self._learned_mass_kg
            self._send("object_held", t)
        return _NOTHING

    def _watch_gate(
        self, inp: ControllerInputs, force: np.ndarray, force_norm: float, held: float, t: float
    ) -> _Watch:
        thresholds = self.config.gate
        grab_held = inp.active_gesture is Gesture.GRAB
        share = load_share(held, self._expected_mass_kg)
        # The lift since the grab's onset: what the grip's own wobble showed as the grab was
        # named and the squeeze built (the onset window, up to the cap) is not a take.
        # What came in sensor steps (a bias jump, a spike) since the contact began is no take.
        steps = self._steps
        carried = carried_force_n(held, self._expected_mass_kg) - steps.lift_correction_n()
        # A hand carries at most the object's weight: more pushes it up into the fingers.
        carried = min(carried, carried_limit_n(self._expected_mass_kg, thresholds))
        lift = self._onset_lift.update(
            carried, thresholds.onset_lift_cap_n, t, thresholds.onset_window_s
        )
        # A take rises at several N/s, a grip's drift far slower: how fast this lift rose,
        # once the onset has settled (a building squeeze raises its own wobble fast).
        if self._onset_lift.settled(t, thresholds.onset_window_s):
            rise = self._lift_rise.update(lift, t, thresholds.fast_window_s)
        else:
            self._lift_rise.reset()
            rise = math.nan
        direction = away_direction_xy(inp.flange_position_base_m, self.config.person_direction_xy)
        pull = pull_force_n(steps.pull_force(force) if steps.steps else force, direction)
        verdict = gate_step(self._dwell, t, grab_held, share, lift, pull, rise, thresholds)
        if verdict.release:
            self._send("release", t, verdict=verdict)
        return verdict, False

    def _watch_verify(
        self, inp: ControllerInputs, force: np.ndarray, force_norm: float, held: float, t: float
    ) -> _Watch:
        cfg = self.config.verify
        payload = self._expected_mass_kg
        if payload is None:
            return _NOTHING
        # Judge the load only once the fingers are fully open and the estimate has settled
        # (a grab can end while the gripper is still opening); a gripper that never reports
        # open is judged after the release timeout (the load then remains: regrasp).
        if inp.gripper_is_open:
            if self._verify_open_s is None:
                self._verify_open_s = t
            since = self._verify_open_s
        else:
            self._verify_open_s = None
            since = self._entered_s + self.config.timeouts.release_s
        if t - since < cfg.settle_s - _EPS_S:
            return _NOTHING
        if held <= cfg.left_fraction * payload:
            self._send("load_left", t)
        elif held >= cfg.remains_fraction * payload:
            self._send("load_remains", t)
        return _NOTHING

    # -- sending -----------------------------------------------------------------------------

    def _send(self, event: str, t: float, **kwargs: Any) -> None:
        state = self._state_id
        if event not in _ALWAYS:
            if state not in _ACCEPTS.get(event, ()):
                return
            if self._sent:  # the chart has moved on this cycle: the next cycle sends it
                self._held_back.append((event, kwargs))
                return
        self._sent.append(event)
        self.chart.send_at(event, t, **kwargs)
        if self.chart.motions:
            self._motion_step = self._step_index  # "done" must describe the new command
        new_state = self._state_id = self.chart.state_id
        if new_state is not state:
            self._watcher = self._watcher_of.get(new_state)
            self._goals_ahead = self.chart.goals_ahead(new_state)
            self._entered_s = t
            self._entered_step = self._step_index
            if new_state is ChartState.ENGAGED:
                self._dwell.reset()
                self._lift_rise.reset()
                # A new contact takes a new onset; a revised guess of one keeps its onset, and
                # so does a grab the detector lost for less than the grace time (the chart
                # kept it in grab_lapsed): the same hands, and by then maybe a take under way.
                if self._contact_lapsed and state is not ChartState.GRAB_LAPSED:
                    self._onset_lift.reset()
                self._contact_lapsed = False
            if new_state is ChartState.ACQUIRE:
                self._acquire_since_s = None
            if new_state is ChartState.VERIFY:
                self._verify_open_s = None

    @property
    def _released(self) -> bool:
        return bool(self.chart.object_released)

    def _fault(self, t: float, reason: str) -> None:
        """Enter the fault state; if even that fails, latch a fault outside the chart."""
        try:
            self._send("fault_detected", t, reason=reason)
        except Exception as exc:
            reason = f"{reason}; then {exc!r}"
        if self._state_id is not ChartState.FAULT:
            self._latched_fault = reason
            self._latched_step = self._step_index
