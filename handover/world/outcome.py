"""How an episode is judged, from the simulator's ground truth (never seen by the controller).

The person holds the object once a grab is active and a take_load or pull has begun. The
outcome is judged when the gripper has fully opened: ``released`` if the person holds the
object then (they keep it and walk away), ``dropped`` if not; ``kept`` if the gripper never
opened; ``fault`` if the chart ended in its fault state. A scenario may also state the chart
states the episode must pass through and those it must never enter: :func:`judge_state_path`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Literal

from behaviors.state_path import path_difference
from behaviors.states import ChartState

Verdict = Literal["released", "dropped", "kept", "fault"]


def judge_outcome(
    *, chart_faulted: bool, gripper_opened_at_s: float | None, person_held_at_open: bool
) -> Verdict:
    """The episode's verdict. ``fault`` wins: the fault state never opens the gripper."""
    if chart_faulted:
        return "fault"
    if gripper_opened_at_s is None:
        return "kept"
    return "released" if person_held_at_open else "dropped"


def judge_state_path(
    expect_states: Sequence[str],
    forbid_states: Sequence[str],
    states: Sequence[Mapping[str, Any]],
) -> str | None:
    """The first difference between the states an episode entered (a summary's ``states``:
    ``{"t", "state"}`` in time order, after the initial ``idle``) and a scenario's
    ``expect_states`` (in order, others may come between) and ``forbid_states``, as one
    sentence; None when they agree or neither is stated."""
    if not expect_states and not forbid_states:
        return None
    entered = [(0.0, str(ChartState.IDLE))]
    entered += [(float(s["t"]), str(s["state"])) for s in states]
    return path_difference(entered, expect_states, forbid_states)
