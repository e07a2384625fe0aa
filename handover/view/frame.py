"""What a viewer shows at one instant, and how it follows the loop's cycle records.

A :class:`ViewFrame` is one instant of an episode as the viewers draw it: the measured joints,
the gripper, the compensated contact force, the chart's state, the detector's current gesture
and probabilities, the release gate's latest reading and the simulator's truth. The loop
writes some of these only when they change (the chart state, the probabilities on detector
hops, the gate while engaged), so :class:`FrameTracker` keeps the latest of each while it
sees every cycle, and hands out a complete frame whenever one is wanted: the live feed every
16th cycle, the Foxglove scene every 10th. A log's playback (:mod:`handover.view.playback`)
builds the same frames from a recorded episode.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from handover.record.cycle import CycleRecord

NO_CONTACT = "no_contact"
#: A gate reading older than this [s] is not current: the gate reads every 2 ms cycle while
#: the chart is engaged and not at all otherwise.
GATE_CURRENT_S = 0.01


@dataclass(frozen=True, slots=True)
class ViewFrame:
    """One instant of an episode, as drawn; times in episode seconds, base frame, SI units."""

    t_s: float
    q_rad: tuple[float, ...]  # (6,) measured joint positions
    gripper_state: str  # open | closing | closed | opening
    gripper_opening: float  # 0 closed .. 1 open
    force_contact_base_n: tuple[float, float, float]  # compensated contact force, base frame
    held_mass_kg: float  # the controller's estimate of what it holds
    chart_state: str = ""  # the chart's state ("" before the first)
    gesture: str = NO_CONTACT  # the detector's gesture: its last onset, no_contact after an offset
    probabilities: dict[str, float] | None = None  # the detector's latest hop
    gate: dict[str, Any] | None = None  # the release gate's latest reading (kept after engaged)
    gate_t_s: float | None = None  # when the gate gave it
    truth: dict[str, Any] | None = None  # simulation only: the person and the object
    #: The measured joints at the cycle the object left the fingers (taken or dropped).
    object_left_q_rad: tuple[float, ...] | None = None

    @property
    def object_in_hand(self) -> bool:
        """The object is between the fingers: the simulator says so, or (no truth: a real arm)
        the controller believes it holds more than 50 g and has not seen it leave."""
        if self.truth is not None and "object_attached" in self.truth:
            gone = self.truth.get("object_taken") or self.truth.get("object_dropped")
            return not gone
        return self.object_left_q_rad is None and self.held_mass_kg > 0.05

    @property
    def gate_engaged(self) -> bool:
        """The gate's reading is this cycle's (the gate reads only while the chart is engaged)."""
        return self.gate_t_s is not None and self.t_s - self.gate_t_s < GATE_CURRENT_S

    @property
    def object_dropped(self) -> bool:
        return bool(self.truth and self.truth.get("object_dropped"))

    @property
    def person_acting(self) -> tuple[str, ...]:
        """The person's actions acting right now (simulation only)."""
        if self.truth is None:
            return ()
        return tuple(self.truth.get("actions") or ())

    @property
    def person_holding(self) -> bool:
        return bool(self.truth and self.truth.get("holding"))


def gesture_after(kind: str, event_gesture: str) -> str:
    """The current gesture after an event: an onset names it, an offset ends it."""
    return event_gesture if kind == "onset" else NO_CONTACT


class FrameTracker:
    """Follows every cycle record and makes a complete :class:`ViewFrame` on request.

    ``update`` costs a few attribute checks a cycle (the loop calls it for the live feed), and
    reads the record only: nothing flows back.
    """

    __slots__ = ("_state", "_gesture", "_probabilities", "_gate", "_gate_t_s", "_truth", "_left_q")

    def __init__(self) -> None:
        self._state = ""
        self._gesture = NO_CONTACT
        self._probabilities: dict[str, float] | None = None
        self._gate: dict[str, Any] | None = None
        self._gate_t_s: float | None = None
        self._truth: dict[str, Any] | None = None
        self._left_q: tuple[float, ...] | None = None

    def update(self, record: CycleRecord) -> None:
        """Take the news of one cycle."""
        if record.chart_state is not None:
            self._state = record.chart_state
        if record.probabilities is not None:
            self._probabilities = record.probabilities
        for event in record.events:
            self._gesture = gesture_after(event.kind, event.gesture.value)
        if record.gate is not None:
            self._gate = record.gate
            self._gate_t_s = record.t_s
        truth = record.truth
        if truth is not self._truth:  # the world shares one dict while nothing changes
            self._truth = truth
            if (
                self._left_q is None
                and truth is not None
                and (truth.get("object_taken") or truth.get("object_dropped"))
            ):
                self._left_q = tuple(record.q_rad.tolist())

    def frame(self, record: CycleRecord) -> ViewFrame:
        """The frame at ``record`` (after :meth:`update` with it)."""
        f = record.force_contact_base_n
        return ViewFrame(
            t_s=float(record.t_s),
            q_rad=tuple(record.q_rad.tolist()),
            gripper_state=record.gripper,
            gripper_opening=float(record.gripper_opening),
            force_contact_base_n=(float(f[0]), float(f[1]), float(f[2])),
            held_mass_kg=float(record.held_mass_kg),
            chart_state=self._state,
            gesture=self._gesture,
            probabilities=dict(self._probabilities) if self._probabilities else None,
            gate=dict(self._gate) if self._gate is not None else None,
            gate_t_s=self._gate_t_s,
            truth=dict(self._truth) if self._truth is not None else None,
            object_left_q_rad=self._left_q,
        )
