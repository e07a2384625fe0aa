"""A tiny scripted world for driving the handover controller cycle by cycle in tests.

A helper module with a unique name (not ``conftest``), imported by the behaviors tests.

``Rig`` plays the loop: it keeps the gripper, the motion and the readings, applies the
controller's commands (the gripper follows its command on the next cycle, a motion takes
``motion_cycles`` cycles), and lets a test override any reading for a cycle.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from behaviors.commands import Hold, MoveTo, Resume, Stop
from behaviors.config import ControllerConfig
from behaviors.controller import ControllerInputs, ControllerOutputs, HandoverController
from perception.gestures import Gesture, GestureEvent

HOME_M = (0.30, 0.10, 0.30)
HANDOVER_M = (0.60, 0.00, 0.30)
PAYLOAD_KG = 0.5
DT_S = 0.002


class Rig:
    """The controller plus a scripted arm, gripper and sensor (deterministic noise)."""

    def __init__(
        self,
        config: ControllerConfig | None = None,
        motion_cycles: int = 20,
        payload_kg: float = PAYLOAD_KG,
    ) -> None:
        self.config = config or ControllerConfig()
        self.payload_kg = payload_kg  # what the held-mass estimate shows while it is held
        self.ctl = HandoverController(self.config, HOME_M, HANDOVER_M)
        self.rng = np.random.default_rng(0)
        self.t_s = 0.0
        self.motion_cycles = motion_cycles
        self.motion_left = 0
        self.gripper_cmd_closed = False
        self.gripper_is_closed = False
        self.object_in_gripper = True
        self.held_mass_kg = 0.0
        self.force_contact_base_n = np.zeros(3)
        self.active = Gesture.NO_CONTACT
        self.flange_m = np.array(HANDOVER_M)
        self.outputs: list[ControllerOutputs] = []

    @property
    def state(self) -> str:
        return self.ctl.state

    @property
    def last(self) -> ControllerOutputs:
        return self.outputs[-1]

    def step(self, events: Iterable[GestureEvent] = (), **overrides: Any) -> ControllerOutputs:
        """Run one cycle; ``overrides`` replace ControllerInputs fields for this cycle only."""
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
        """Run cycles for ``duration_s`` with constant overrides; return their outputs."""
        n = int(round(duration_s / DT_S))
        return [self.step(**overrides) for _ in range(n)]

    def ramp_force(
        self, target_n: Any, duration_s: float = 0.05, **overrides: Any
    ) -> list[ControllerOutputs]:
        """Move the contact force linearly to ``target_n`` (base frame) over ``duration_s``, as
        a hand builds force (a change within one cycle is a sensor step, which the gate
        discounts); return the outputs of those cycles."""
        start = self.force_contact_base_n.copy()
        target = np.asarray(target_n, dtype=float)
        n = max(1, int(round(duration_s / DT_S)))
        outs = []
        for k in range(1, n + 1):
            self.force_contact_base_n = start + (target - start) * (k / n)
            outs.append(self.step(**overrides))
        return outs

    def run_until(self, state: str, max_s: float = 30.0, **overrides: Any) -> ControllerOutputs:
        """Run until the controller is in ``state``; fail after ``max_s`` of loop time."""
        for _ in range(int(round(max_s / DT_S))):
            out = self.step(**overrides)
            if out.state == state:
                return out
        raise AssertionError(f"never reached {state}; stuck in {self.state}")

    def sent(self) -> list[str]:
        """Every chart event sent so far, in order."""
        return [e for out in self.outputs for e in out.events_sent]

    def onset(
        self, gesture: Gesture, revision: bool = False, **overrides: Any
    ) -> ControllerOutputs:
        self.active = gesture
        event = GestureEvent(self.t_s, "onset", gesture, revision=revision)
        return self.step([event], **overrides)

    def offset(
        self, gesture: Gesture, revision: bool = False, **overrides: Any
    ) -> ControllerOutputs:
        self.active = Gesture.NO_CONTACT
        event = GestureEvent(self.t_s, "offset", gesture, revision=revision)
        return self.step([event], **overrides)

    def revise(self, old: Gesture, new: Gesture) -> ControllerOutputs:
        """The detector revises ``old`` into ``new``: offset and onset at the same time."""
        self.active = new
        return self.step(
            [
                GestureEvent(self.t_s, "offset", old, revision=True),
                GestureEvent(self.t_s, "onset", new, revision=True),
            ]
        )

    def to_present(self) -> ControllerOutputs:
        """Acquire, carry and arrive; return the first output in ``present``."""
        return self.run_until("present", max_s=5.0)

    def to_engaged(self, settle: bool = True) -> ControllerOutputs:
        """Present, then a grab; with ``settle`` the grip then holds still for the gate's onset
        window (a person's squeeze builds before they take the load): what a test does next
        is a change after the grab's onset."""
        self.to_present()
        out = self.onset(Gesture.GRAB)
        if settle and self.config.gate.onset_window_s > 0.0:
            out = self.run(self.config.gate.onset_window_s)[-1]
        return out
