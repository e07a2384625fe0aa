"""The handover controller in a tiny scripted world, driven cycle by cycle.

:class:`ControllerRig` plays the loop around :class:`behaviors.controller.HandoverController`:
it keeps a gripper (it follows its command on the next cycle), a motion (a ``MoveTo`` or
``Resume`` takes ``motion_cycles`` cycles; ``Hold`` and ``Stop`` end it), the held-mass
estimate (the payload while the closed gripper holds the object), the compensated contact
force and the detector's gesture state; a test sends gesture events (:meth:`onset`,
:meth:`offset`, :meth:`revise`), sets readings, or overrides any
:class:`~behaviors.controller.ControllerInputs` field for one cycle (:meth:`step`).

:meth:`ControllerRig.reach` takes the controller to any state by name along a known script
(:data:`ROUTES`); every output is kept, so a test can assert on the states visited
(:meth:`states`, :meth:`assert_path`), the commands issued (:meth:`motions`,
:meth:`gripper_changes`) and the gate's verdicts (:meth:`verdicts`). The raw wrench carries
seeded noise (a frozen reading is a fault): same script, same outputs, bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from behaviors.commands import Hold, MotionCommand, MoveTo, Resume, Stop
from behaviors.controller import ControllerInputs, ControllerOutputs, HandoverController
from behaviors.release_gate import GateVerdict
from behaviors.state_path import StateEntry, path_difference
from behaviors.states import ChartState
from behaviors.testing.chart_paths import HANDOVER_M, HOME_M
from behaviors.testing.config_source import ConfigSource, controller_config
from perception.gestures import Gesture, GestureEvent

#: The object's mass [kg] the held-mass estimate shows while the gripper holds it.
PAYLOAD_KG = 0.5
#: The control period [s] (500 Hz).
DT_S = 0.002


class ControllerRig:
    """The controller plus a scripted arm, gripper, held mass and sensor.

    ``config``: a :class:`~behaviors.config.ControllerConfig`, a controller.toml path, or
    None (the defaults). ``motion_cycles``: how many cycles each motion takes.
    ``payload_kg``: what the held-mass estimate shows while the object is held.
    """

    def __init__(
        self,
        config: ConfigSource = None,
        motion_cycles: int = 20,
        payload_kg: float = PAYLOAD_KG,
        home_position_m: Any = HOME_M,
        handover_position_m: Any = HANDOVER_M,
    ) -> None:
        self.config = controller_config(config)
        self.payload_kg = payload_kg
        self.ctl = HandoverController(self.config, home_position_m, handover_position_m)
        self.rng = np.random.default_rng(0)
        self.t_s = 0.0
        self.motion_cycles = motion_cycles
        self.motion_left = 0
        self.gripper_cmd_closed = False
        self.gripper_is_closed = False
        #: The object is in the gripper: while it is closed the held mass reads the payload.
        self.object_in_gripper = True
        #: The held-mass estimate [kg] otherwise (gripper open, or the object gone).
        self.held_mass_kg = 0.0
        #: The compensated contact force (3,) [N, base frame] of every cycle from now on.
        self.force_contact_base_n = np.zeros(3)
        #: The detector's current gesture (set by onset, offset and revise).
        self.active = Gesture.NO_CONTACT
        self.flange_m = np.array(handover_position_m, dtype=float)
        #: Every cycle's outputs, in order.
        self.outputs: list[ControllerOutputs] = []

    # -- driving -----------------------------------------------------------------------------

    @property
    def state(self) -> ChartState:
        """The controller's state now."""
        return self.ctl.state

    @property
    def last(self) -> ControllerOutputs:
        """The last cycle's outputs."""
        return self.outputs[-1]

    def step(self, events: Iterable[GestureEvent] = (), **overrides: Any) -> ControllerOutputs:
        """Run one cycle with the gesture ``events`` new this cycle; ``overrides`` replace
        :class:`ControllerInputs` fields for this cycle only. Returns its outputs."""
        held = self.held_mass_kg
        if self.gripper_is_closed and self.object_in_gripper and "held_mass_kg" not in overrides:
            held = self.payload_kg
        fields: dict[str, Any] = dict(
            t_s=self.t_s,
            wrench_raw_sensor=self.rng.normal(0.0, 0.1, 6) + np.array([0, 0, -10.0, 0, 0, 0]),
            force_contact_base_n=self.force_contact_base_n,
            held_mass_kg=held,
            gripper_is_closed=self.gripper_is_closed,
            gripper_is_open=not self.gripper_is_closed,
            motion_done=self.motion_left == 0,
            flange_position_base_m=self.flange_m,
            events=tuple(events),
            active_gesture=self.active,
        )
        fields.update(overrides)
        out = self.ctl.step(ControllerInputs(**fields))
        self.outputs.append(out)
        self._apply(out)
        self.t_s = round(self.t_s + DT_S, 9)
        return out

    def _apply(self, out: ControllerOutputs) -> None:
        self.gripper_is_closed = self.gripper_cmd_closed
        self.gripper_cmd_closed = out.gripper_cmd_closed
        for motion in out.motions:
            if isinstance(motion, MoveTo | Resume):
                self.motion_left = self.motion_cycles
            elif isinstance(motion, Hold | Stop):
                self.motion_left = 0
        if self.motion_left > 0:
            self.motion_left -= 1

    def run(self, duration_s: float, **overrides: Any) -> list[ControllerOutputs]:
        """Run cycles for ``duration_s`` [s] with constant ``overrides``; return their outputs."""
        n = int(round(duration_s / DT_S))
        return [self.step(**overrides) for _ in range(n)]

    def ramp_force(
        self, target_n: Any, duration_s: float = 0.05, **overrides: Any
    ) -> list[ControllerOutputs]:
        """Move the contact force linearly to ``target_n`` (3,) [N, base frame] over
        ``duration_s`` [s], as a hand builds force (a change within one cycle is a sensor
        step, which the gate discounts); return the outputs of those cycles."""
        start = self.force_contact_base_n.copy()
        target = np.asarray(target_n, dtype=float)
        n = max(1, int(round(duration_s / DT_S)))
        outs = []
        for k in range(1, n + 1):
            self.force_contact_base_n = start + (target - start) * (k / n)
            outs.append(self.step(**overrides))
        return outs

    def run_until(self, state: str, max_s: float = 30.0, **overrides: Any) -> ControllerOutputs:
        """Run until the controller is in ``state``; return that cycle's outputs. Raises
        ``AssertionError`` naming where it is after ``max_s`` [s] of loop time."""
        for _ in range(int(round(max_s / DT_S))):
            out = self.step(**overrides)
            if out.state == state:
                return out
        raise AssertionError(f"never reached {state}; stuck in {self.state}")

    def onset(
        self, gesture: Gesture, revision: bool = False, **overrides: Any
    ) -> ControllerOutputs:
        """One cycle with the detector's onset of ``gesture`` (it stays active); ``overrides``
        as in :meth:`step`."""
        self.active = gesture
        event = GestureEvent(self.t_s, "onset", gesture, revision=revision)
        return self.step([event], **overrides)

    def offset(
        self, gesture: Gesture, revision: bool = False, **overrides: Any
    ) -> ControllerOutputs:
        """One cycle with the detector's offset of ``gesture`` (no contact from now on);
        ``overrides`` as in :meth:`step`."""
        self.active = Gesture.NO_CONTACT
        event = GestureEvent(self.t_s, "offset", gesture, revision=revision)
        return self.step([event], **overrides)

    def revise(self, old: Gesture, new: Gesture, **overrides: Any) -> ControllerOutputs:
        """The detector revises ``old`` into ``new``: offset and onset in the same cycle;
        ``overrides`` as in :meth:`step`."""
        self.active = new
        events = [
            GestureEvent(self.t_s, "offset", old, revision=True),
            GestureEvent(self.t_s, "onset", new, revision=True),
        ]
        return self.step(events, **overrides)

    def to_present(self) -> ControllerOutputs:
        """Acquire, carry and arrive; return the first output in ``present``."""
        return self.run_until(ChartState.PRESENT, max_s=5.0)

    def to_engaged(self, settle: bool = True) -> ControllerOutputs:
        """Present, then a grab; with ``settle`` the grip then holds still for the gate's onset
        window (a person's squeeze builds before they take the load): what a test does next
        is a change after the grab's onset."""
        self.to_present()
        out = self.onset(Gesture.GRAB)
        if settle and self.config.gate.onset_window_s > 0.0:
            out = self.run(self.config.gate.onset_window_s)[-1]
        return out

    def reach(self, state: str) -> ControllerOutputs:
        """Drive a fresh rig to ``state`` along :data:`ROUTES` (a script of gestures and
        readings) and return the first output in it. Every state but ``idle`` (a fresh rig's)
        has a route. Raises ``KeyError`` for a state without one, ``AssertionError`` if the
        script does not lead there (the configuration or the controller changed the way)."""
        target = ChartState(state)
        if self.outputs:
            raise RuntimeError("reach() starts from a fresh rig (no cycle run yet)")
        chain = []
        at: ChartState | None = target
        while at is not None:
            before, script = ROUTES[at]
            chain.append((at, script))
            at = before
        out: ControllerOutputs | None = None
        for at, script in reversed(chain):
            out = script(self)
            if out.state != at:
                raise AssertionError(f"the route to {state!r} ends in {out.state!r} at {at!r}")
        assert out is not None
        return out

    # -- what it did -------------------------------------------------------------------------

    def entered(self) -> list[StateEntry]:
        """Each state entered, with its time [s], in order: ``idle`` at 0 s first."""
        entries: list[StateEntry] = [(0.0, str(ChartState.IDLE))]
        for out in self.outputs:
            if out.state != entries[-1][1]:
                entries.append((out.t_s, str(out.state)))
        return entries

    def states(self) -> list[str]:
        """The states visited, in order (``idle`` first; a state entered twice is listed
        twice)."""
        return [state for _, state in self.entered()]

    def assert_path(self, expect: Sequence[str] = (), forbid: Iterable[str] = ()) -> None:
        """Assert that the states visited pass through ``expect`` in order (others may come
        between) and never enter one of ``forbid``; the ``AssertionError`` names the first
        difference (:func:`behaviors.state_path.path_difference`)."""
        difference = path_difference(self.entered(), expect, forbid)
        if difference is not None:
            raise AssertionError(difference)

    def sent(self) -> list[str]:
        """Every chart event sent so far, in order."""
        return [e for out in self.outputs for e in out.events_sent]

    def motions(self) -> list[MotionCommand]:
        """Every motion command issued so far, in order."""
        return [m for out in self.outputs for m in out.motions]

    def gripper_changes(self) -> list[tuple[float, bool]]:
        """(t [s], closed) for the first cycle and every cycle the gripper command changed."""
        changes: list[tuple[float, bool]] = []
        for out in self.outputs:
            if not changes or out.gripper_cmd_closed != changes[-1][1]:
                changes.append((out.t_s, out.gripper_cmd_closed))
        return changes

    def verdicts(self) -> list[GateVerdict]:
        """The release gate's verdict of every cycle it was consulted (``engaged``)."""
        return [out.gate for out in self.outputs if out.gate is not None]


def _tap(rig: ControllerRig) -> ControllerOutputs:
    rig.onset(Gesture.TAP)
    return rig.offset(Gesture.TAP)


def _grab_lapsed(rig: ControllerRig) -> ControllerOutputs:
    return rig.offset(Gesture.GRAB)


def _releasing(rig: ControllerRig) -> ControllerOutputs:
    # The grip settles over the gate's onset window, then the person carries 60 % of the
    # weight (the held mass falls to 40 %).
    rig.run(rig.config.gate.onset_window_s)
    return rig.run_until(ChartState.RELEASING, max_s=1.0, held_mass_kg=0.4 * rig.payload_kg)


def _verify(rig: ControllerRig) -> ControllerOutputs:
    # The person lets go while the gripper opens: the load is judged at once.
    return rig.offset(Gesture.GRAB)


def _retreat(rig: ControllerRig) -> ControllerOutputs:
    rig.object_in_gripper = False
    rig.held_mass_kg = 0.0
    return rig.run_until(ChartState.RETREAT, max_s=2.0)


def _regrasp(rig: ControllerRig) -> ControllerOutputs:
    return rig.run_until(ChartState.REGRASP, max_s=3.0, held_mass_kg=rig.payload_kg)


def _bump_limit(rig: ControllerRig) -> ControllerOutputs:
    while True:
        out = rig.onset(Gesture.TAP)
        if out.state != ChartState.TRANSPORT_PAUSED:
            return out
        rig.offset(Gesture.TAP)
        rig.run_until(ChartState.TRANSPORT, max_s=2.0)


def _stop(rig: ControllerRig) -> ControllerOutputs:
    rig.ctl.request_stop("stop requested by the test")
    return rig.step()


#: How :meth:`ControllerRig.reach` gets to each state: (the state it starts from, a script
#: that goes on from there and returns the first output in the state). With the shipped
#: defaults and the rig's defaults, every route takes a few seconds of loop time at most.
ROUTES: Mapping[
    ChartState, tuple[ChartState | None, Callable[[ControllerRig], ControllerOutputs]]
] = {
    ChartState.ACQUIRE: (None, lambda rig: rig.step()),
    ChartState.TRANSPORT: (ChartState.ACQUIRE, lambda rig: rig.run_until(ChartState.TRANSPORT)),
    ChartState.TRANSPORT_PAUSED: (ChartState.TRANSPORT, lambda rig: rig.onset(Gesture.TOUCH)),
    ChartState.PRESENT: (ChartState.TRANSPORT, lambda rig: rig.to_present()),
    ChartState.APPROACH: (ChartState.PRESENT, _tap),
    ChartState.ENGAGED: (ChartState.PRESENT, lambda rig: rig.onset(Gesture.GRAB)),
    ChartState.GRAB_LAPSED: (ChartState.ENGAGED, _grab_lapsed),
    ChartState.SLIPPING: (ChartState.GRAB_LAPSED, lambda rig: rig.onset(Gesture.SLIP)),
    ChartState.RELEASING: (ChartState.ENGAGED, _releasing),
    ChartState.VERIFY: (ChartState.RELEASING, _verify),
    ChartState.REGRASP: (ChartState.VERIFY, _regrasp),
    ChartState.RETREAT: (ChartState.VERIFY, _retreat),
    ChartState.RETREAT_PAUSED: (ChartState.RETREAT, lambda rig: rig.onset(Gesture.TOUCH)),
    ChartState.DONE: (ChartState.RETREAT, lambda rig: rig.run_until(ChartState.DONE)),
    ChartState.SAFE_HOLD: (ChartState.TRANSPORT, _bump_limit),
    ChartState.STOPPED: (ChartState.PRESENT, _stop),
    ChartState.FAULT: (ChartState.PRESENT, lambda rig: rig.step(held_mass_kg=float("nan"))),
}
