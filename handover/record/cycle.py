"""One control cycle's data as the loop hands it to the recorder.

Arrays are shared, not copied: the loop hands over read-only or per-cycle arrays that nothing
writes into later (a recorder may keep them). Optional fields are ``None`` on cycles where
nothing new happened (probabilities only on detector hops, the chart state only when it
changes), so a recorder writes a topic only when there is news.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from behaviors.states import ChartState
from perception.gestures import GestureEvent


@dataclass(slots=True)
class CycleRecord:
    """What the controller saw and did in one 2 ms cycle; times in episode seconds."""

    t_s: float
    q_rad: np.ndarray  # (6,) measured joint positions
    dq_rad_s: np.ndarray  # (6,) measured joint velocities
    q_cmd_rad: np.ndarray  # (6,) commanded joint positions (servo target)
    wrench_raw_sensor: np.ndarray  # (6,) raw reading [N, Nm], sensor frame
    wrench_contact_sensor: np.ndarray  # (6,) compensated contact wrench, sensor frame
    force_contact_base_n: np.ndarray  # (3,) compensated contact force, base frame
    held_mass_kg: float  # the controller's estimate of what it carries
    gripper: str  # measured gripper state: open | closing | closed | opening
    gripper_opening: float  # 0 closed .. 1 open
    gripper_cmd_closed: bool  # what the controller commands
    compute_us: float  # controller compute in this cycle, wall clock (simulator step excluded)
    chart_state: ChartState | None = None  # set on the cycle the state changes
    probabilities: dict[str, float] | None = None  # set on detector hops
    events: tuple[GestureEvent, ...] = ()
    gate: dict[str, Any] | None = None  # release-gate inputs and verdict, while engaged
    truth: dict[str, Any] | None = None  # simulation only: the person's actions and grip
    notes: list[str] = field(default_factory=list)  # controller log lines of this cycle
    #: The motion state the detector received (perception.motion.MOTION_COLUMNS), or None.
    motion: list[float] | None = None
    compute_cpu_us: float = 0.0  # the same on the thread's CPU clock (excludes preemption)
