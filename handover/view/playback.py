"""Playing an episode log back: the frame at any time, and the player's clock.

:class:`LogPlayback` indexes an :class:`~handover.record.reader.EpisodeLog` once, so that
:meth:`LogPlayback.frame_at` gives the :class:`~handover.view.frame.ViewFrame` at any episode
time by binary search (the latest message of each topic at or before that time, as the live
feed's tracker would have kept it). :class:`PlayerClock` is the time slider's clock: playing
or paused, at a speed, advanced by the wall-clock time between two displayed frames.
"""

from __future__ import annotations

import bisect
from typing import Any

import numpy as np

from handover.record.reader import EpisodeLog
from handover.view.feed import ViewSetup
from handover.view.frame import NO_CONTACT, ViewFrame, gesture_after
from perception.gestures import LABELS


def _at_or_before(times: list[float], t_s: float) -> int:
    """Index of the last time <= ``t_s`` (-1 if none)."""
    return bisect.bisect_right(times, t_s) - 1


class LogPlayback:
    """Random access to an episode log's frames."""

    def __init__(self, log: EpisodeLog) -> None:
        self.log = log
        self.setup = ViewSetup.from_metadata(log.metadata.get("setup"))
        self.duration_s = log.duration_s
        self._t = log.t_s.tolist()
        self._gripper_t = log.gripper_t_s.tolist()
        self._state_t = [t for t, _ in log.states]
        self._prob_t = log.probabilities_t_s.tolist()
        self._gate_t = [t for t, _ in log.gate]
        self._truth_t = [t for t, _ in log.truth]
        # The detector's gesture after each event, in emit order.
        gesture = NO_CONTACT
        self._event_t = log.event_emit_t_s.tolist()
        self._gesture: list[str] = []
        for event in log.events:
            gesture = gesture_after(event.kind, event.gesture.value)
            self._gesture.append(gesture)
        # The joints at the first cycle whose truth says the object left the fingers.
        self._left: list[tuple[float, tuple[float, ...]]] = []
        for t, truth in log.truth:
            if truth.get("object_taken") or truth.get("object_dropped"):
                i = max(_at_or_before(self._t, t), 0)
                self._left.append((t, tuple(log.q_rad[i].tolist())))
                break

    def frame_at(self, t_s: float) -> ViewFrame:
        """The frame at episode time ``t_s`` [s] (clamped to the log)."""
        log = self.log
        i = min(max(_at_or_before(self._t, t_s), 0), len(self._t) - 1)
        t = self._t[i]
        g = _at_or_before(self._gripper_t, t)
        s = _at_or_before(self._state_t, t)
        p = _at_or_before(self._prob_t, t)
        e = _at_or_before(self._event_t, t)
        gate_i = _at_or_before(self._gate_t, t)
        truth_i = _at_or_before(self._truth_t, t)
        probabilities: dict[str, float] | None = None
        if p >= 0:
            probabilities = {
                label: float(v) for label, v in zip(LABELS, log.probabilities[p], strict=True)
            }
        gate: dict[str, Any] | None = log.gate[gate_i][1] if gate_i >= 0 else None
        left = next((q for when, q in self._left if when <= t), None)
        f = log.force_contact_base_n[i]
        return ViewFrame(
            t_s=t,
            q_rad=tuple(log.q_rad[i].tolist()),
            gripper_state=log.gripper_state[g] if g >= 0 else "open",
            gripper_opening=float(log.gripper_opening[g]) if g >= 0 else 1.0,
            force_contact_base_n=(float(f[0]), float(f[1]), float(f[2])),
            held_mass_kg=float(log.held_mass_kg[i]),
            chart_state=log.states[s][1] if s >= 0 else "",
            gesture=self._gesture[e] if e >= 0 else NO_CONTACT,
            probabilities=probabilities,
            gate=dict(gate) if gate is not None else None,
            gate_t_s=self._gate_t[gate_i] if gate_i >= 0 else None,
            truth=dict(log.truth[truth_i][1]) if truth_i >= 0 else None,
            object_left_q_rad=left,
        )


class PlayerClock:
    """Playback time [s] in ``[0, duration_s]``: play, pause, seek, at ``speed`` times real time.

    Reaching the end pauses there; playing from the end starts over.
    """

    def __init__(self, duration_s: float, speed: float = 1.0) -> None:
        self.duration_s = max(float(duration_s), 0.0)
        self.t_s = 0.0
        self.speed = speed
        self.playing = False

    def play(self) -> None:
        if self.t_s >= self.duration_s:
            self.t_s = 0.0
        self.playing = True

    def pause(self) -> None:
        self.playing = False

    def seek(self, t_s: float) -> None:
        self.t_s = float(np.clip(t_s, 0.0, self.duration_s))

    def advance(self, wall_dt_s: float) -> float:
        """Move on by ``wall_dt_s`` of wall-clock time (if playing); returns the new time."""
        if self.playing:
            self.t_s = min(self.t_s + wall_dt_s * self.speed, self.duration_s)
            if self.t_s >= self.duration_s:
                self.playing = False
        return self.t_s
