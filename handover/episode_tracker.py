"""The summary's facts, collected cycle by cycle from what each cycle recorded.

:class:`EpisodeTracker` keeps the state changes and gesture events with their times, the
per-cycle compute, the largest contact force, and the release instants (from the simulator's
ground truth when the record carries it, else from the gripper), and turns them into the
summary keys every ``handover`` command reports.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from behaviors.states import ChartState
from handover.loop import HandoverLoop
from handover.record.cycle import CycleRecord
from handover.world.outcome import judge_outcome
from perception.gestures import GestureEvent


def gesture_event_dict(event: GestureEvent) -> dict[str, object]:
    """A gesture event as the JSON summary lists it."""
    return {
        "t": round(event.t_s, 4),
        "kind": event.kind,
        "gesture": event.gesture.value,
        "confidence": round(float(event.confidence), 3),
        "revision": event.revision,
    }


class EpisodeTracker:
    """Collects the summary's facts as the episode runs (from what each cycle recorded)."""

    def __init__(self) -> None:
        self.states: list[dict[str, Any]] = []
        self.events: list[dict[str, Any]] = []
        self.compute_us: list[float] = []
        self.compute_cpu_us: list[float] = []
        self.max_force_n = 0.0
        self.t_release_cmd: float | None = None
        self.t_take_start: float | None = None
        self.t_released: float | None = None
        self.held_at_open: bool | None = None  # simulation only: did the person hold it
        self.final_state = ""

    def update(self, record: CycleRecord, state: str) -> None:
        if record.chart_state is not None:
            self.states.append({"t": round(record.t_s, 4), "state": record.chart_state})
        self.final_state = state
        for event in record.events:
            self.events.append(gesture_event_dict(event))
        self.compute_us.append(record.compute_us)
        self.compute_cpu_us.append(record.compute_cpu_us)
        f = record.wrench_contact_sensor
        force = math.hypot(f[0], f[1], f[2])
        if force > self.max_force_n:  # NaN compares false
            self.max_force_n = force
        truth = record.truth or {}
        if self.t_release_cmd is None and record.chart_state == ChartState.RELEASING:
            self.t_release_cmd = record.t_s
            self.t_take_start = truth.get("take_start_s")
        if self.t_released is None and self.t_release_cmd is not None:
            if "object_taken" in truth:  # the simulator says when the object left the fingers
                if truth["object_taken"] or truth["object_dropped"]:
                    self.t_released = record.t_s
                    self.held_at_open = bool(truth["object_taken"])
            elif record.gripper == "open":  # a real arm, or a replay: the gripper says so
                self.t_released = record.t_s
                if "holding" in truth:  # a replay of a simulated episode knows the person
                    self.held_at_open = bool(truth["holding"])

    def summary(self, loop: HandoverLoop, t_end_s: float, wall_s: float) -> dict[str, Any]:
        """The summary keys this tracker knows (the caller adds the scenario's)."""
        outputs = loop.last_outputs
        faulted = outputs is not None and outputs.outcome == "fault"
        if self.held_at_open is None and self.t_released is not None:
            # A real arm has no ground truth: the controller's verify step decides.
            outcome: str = (outputs.outcome or "kept") if outputs is not None else "kept"
        else:
            outcome = judge_outcome(
                chart_faulted=faulted,
                gripper_opened_at_s=self.t_released,
                person_held_at_open=bool(self.held_at_open),
            )
        latency = None
        if self.t_release_cmd is not None and self.t_take_start is not None:
            latency = round(self.t_release_cmd - self.t_take_start, 4)
        us = np.asarray(self.compute_us) if self.compute_us else np.zeros(1)
        cpu = np.asarray(self.compute_cpu_us) if self.compute_cpu_us else np.zeros(1)
        return {
            "outcome": outcome,
            "t_take_start": _r(self.t_take_start),
            "t_release_cmd": _r(self.t_release_cmd),
            "t_released": _r(self.t_released),
            "release_latency_s": latency,
            "max_contact_force_n": round(self.max_force_n, 3),
            "cycle_time_us": {
                "p50": round(float(np.percentile(us, 50)), 1),
                "p99": round(float(np.percentile(us, 99)), 1),
                "max": round(float(us.max()), 1),
            },
            "cycle_cpu_us": {
                "p50": round(float(np.percentile(cpu, 50)), 1),
                "p99": round(float(np.percentile(cpu, 99)), 1),
                "max": round(float(cpu.max()), 1),
            },
            "rtf": round(t_end_s / wall_s, 2) if wall_s > 0 else None,
            "duration_s": round(t_end_s, 3),
            "final_state": self.final_state,
            "fault_reason": outputs.fault_reason if outputs is not None else None,
            "stop_reason": outputs.stop_reason if outputs is not None else None,
            "identified_mass_kg": (
                round(loop.grasp.mass_kg, 4) if loop.grasp is not None else None
            ),
            "events": self.events,
            "states": self.states,
        }


def _r(value: float | None) -> float | None:
    return None if value is None else round(value, 4)
