"""The handover chart's states by name, and the groups of states the code acts on.

:class:`ChartState` is a ``StrEnum`` whose values are the chart's state ids
(:class:`behaviors.chart.HandoverChart`): a member equals its id as a string, so summaries,
the ``/chart/state`` topic and the tests see the same strings (``"releasing"``) as before.
Code that compares or names a chart state uses a member or one of the groups below, never
the id as a literal; tests/behaviors/test_chart_states.py checks both the enum against the
chart and the packages for literals.
"""

from __future__ import annotations

import enum


class ChartState(enum.StrEnum):
    """One leaf state of the handover chart (docs/chart.md describes each)."""

    IDLE = "idle"
    ACQUIRE = "acquire"
    TRANSPORT = "transport"
    TRANSPORT_PAUSED = "transport_paused"
    PRESENT = "present"
    APPROACH = "approach"
    ENGAGED = "engaged"
    GRAB_LAPSED = "grab_lapsed"
    SLIPPING = "slipping"
    RELEASING = "releasing"
    VERIFY = "verify"
    REGRASP = "regrasp"
    RETREAT = "retreat"
    RETREAT_PAUSED = "retreat_paused"
    DONE = "done"
    SAFE_HOLD = "safe_hold"
    STOPPED = "stopped"
    FAULT = "fault"


S = ChartState

#: The arm moves to a goal; ``arrived`` ends the state.
MOVING = frozenset({S.TRANSPORT, S.APPROACH, S.RETREAT})
#: A bump paused the motion; ``contact_cleared`` resumes it.
PAUSED = frozenset({S.TRANSPORT_PAUSED, S.RETREAT_PAUSED})
#: The object is offered at the handover pose: a grab engages.
OFFERING = frozenset({S.PRESENT, S.APPROACH})
#: A person has hold of the object (or just lost it): the arm stands still with the gripper
#: closed and the re-zero and load model untouched, as in ``releasing``.
HANDLING = frozenset({S.ENGAGED, S.GRAB_LAPSED, S.SLIPPING})
#: From the first grab to the verdict on the load: a person may be carrying part of it.
HANDING_OVER = HANDLING | {S.RELEASING, S.VERIFY, S.REGRASP}
#: The object's weight reads as "contact": the load model does not include it yet.
BEFORE_LOAD_MODEL = frozenset({S.IDLE, S.ACQUIRE})
#: States in which the wrist sensor's bias must not track drift. A person may touch the
#: object (handing over), or (acquire) the object's weight is on the sensor before the load
#: model includes it: the tracker would fold part of that weight into the bias (5 % of a 2 kg
#: object over the acquire's 0.4 s), the mass learned at acquire would be that much low, and
#: the missing weight would show as a lasting "contact" all through transport.
NO_DRIFT_TRACKING = HANDING_OVER | {S.ACQUIRE}
#: The chart's final states: the episode is over.
FINAL = frozenset({S.DONE, S.SAFE_HOLD, S.STOPPED, S.FAULT})
#: The operating states: ``stop_requested`` (the safe stop) and ``fault_detected`` leave each.
OPERATING = frozenset(ChartState) - FINAL
#: The arm waits at home to carry the object to the handover pose: that goal is known.
BEFORE_TRANSPORT = frozenset({S.IDLE, S.ACQUIRE})
#: At the handover pose, until the retreat: the retreat's goal (home) is known.
BEFORE_RETREAT = OFFERING | HANDING_OVER

del S
