"""Property tests: what can never open the gripper.

Random scripts of gestures, forces, loads, waits and faults drive the controller (through
the scripted rig) from the first cycle: taps, touches, slips and bumps alone never reach
``releasing``; a grab without the load share or the pull never does; after a fault nothing
does, and the gripper never goes from closed to open.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from behaviors_rig import PAYLOAD_KG, Rig
from hypothesis import given
from hypothesis import strategies as st

from behaviors.chart import HandoverChart
from behaviors.config import ControllerConfig
from behaviors.release_gate import GateVerdict
from perception.gestures import Gesture

NON_GRAB = [Gesture.TAP, Gesture.TOUCH, Gesture.SLIP]
CFG = ControllerConfig()

force_xy = st.tuples(st.floats(-25.0, 25.0), st.floats(-25.0, 25.0))


def _actions(gestures: list[Gesture], pull_max_n: float, share_max: float) -> Any:
    """A strategy of rig actions; forces pull at most ``pull_max_n`` away from the base."""
    gesture = st.sampled_from(gestures)
    held = st.floats(PAYLOAD_KG * (1.0 - share_max), PAYLOAD_KG)
    return st.lists(
        st.one_of(
            st.tuples(st.just("onset"), gesture),
            st.tuples(st.just("offset"), gesture),
            st.tuples(st.just("revise"), gesture, gesture),
            st.tuples(st.just("wait"), st.integers(1, 150)),
            st.tuples(st.just("force"), st.floats(-25.0, pull_max_n), st.floats(-25.0, 25.0)),
            st.tuples(st.just("load"), held),
        ),
        max_size=25,
    )


def _play(rig: Rig, actions: list[tuple]) -> None:
    for action in actions:
        kind = action[0]
        if kind == "onset":
            rig.onset(action[1])
        elif kind == "offset":
            rig.offset(action[1])
        elif kind == "revise":
            rig.revise(action[1], action[2])
        elif kind == "wait":
            rig.run(action[1] * 0.002)
        elif kind == "force":
            # x is away from the base at the handover pose; the cap bounds the pull
            rig.force_contact_base_n = np.array([action[1], action[2], 0.0])
        elif kind == "load":
            rig.held_mass_kg = action[1]
            rig.object_in_gripper = False  # the script decides the held mass from now on
        if rig.last.done:
            return


def _never_opened(rig: Rig) -> bool:
    return all(o.gripper_cmd_closed for o in rig.outputs[1:]) and not any(
        o.state == "releasing" for o in rig.outputs
    )


@given(actions=_actions(NON_GRAB, pull_max_n=25.0, share_max=1.0), cycles=st.integers(5, 300))
def test_taps_touches_slips_and_bumps_alone_never_release(actions: list, cycles: int) -> None:
    rig = Rig(motion_cycles=cycles)
    _play(rig, [("wait", 10), *actions, ("wait", 300)])
    assert _never_opened(rig)


_GATE = ControllerConfig().gate


@given(
    actions=_actions(
        [*NON_GRAB, Gesture.GRAB],
        pull_max_n=0.97 * _GATE.min_pull_n,
        share_max=0.97 * _GATE.min_load_share,
    )
)
def test_a_grab_without_load_share_or_pull_never_releases(actions: list) -> None:
    rig = Rig()
    rig.to_present()
    _play(rig, [*actions, ("onset", Gesture.GRAB), ("wait", 200)])
    assert rig.state == "engaged"  # the gate was consulted, and kept closed
    assert _never_opened(rig)


fault_inputs = st.sampled_from(
    [
        {"wrench_raw_sensor": np.array([np.nan, 0, 0, 0, 0, 0])},
        {"wrench_raw_sensor": np.array([0, 0, 49.0, 0, 0, 0])},
        {"force_contact_base_n": np.array([45.0, 0, 0])},
        {"held_mass_kg": float("inf")},
        {"wrench_raw_sensor": np.zeros(4)},
    ]
)


@given(
    before=_actions([*NON_GRAB, Gesture.GRAB], pull_max_n=25.0, share_max=1.0),
    after=_actions([*NON_GRAB, Gesture.GRAB], pull_max_n=25.0, share_max=1.0),
    fault=fault_inputs,
)
def test_after_a_fault_nothing_opens_the_gripper(before: list, after: list, fault: dict) -> None:
    rig = Rig()
    rig.to_present()
    _play(rig, before)
    if rig.last.done:
        return
    closed_at_fault = rig.step(**fault).gripper_cmd_closed
    n = len(rig.outputs)
    assert rig.state == "fault"
    rig.run(0.002)  # the chart ignores everything from here on
    _play(
        rig, [*after, ("onset", Gesture.GRAB), ("load", 0.0), ("force", 10.0, 0.0), ("wait", 100)]
    )
    later = rig.outputs[n - 1 :]
    assert all(o.state == "fault" and o.outcome == "fault" for o in later)
    assert all(o.gripper_cmd_closed is closed_at_fault for o in later)
    assert closed_at_fault or rig.ctl.chart.object_released


CHART_EVENTS = sorted(
    {str(e) for s in HandoverChart.states_map.values() for t in s.transitions for e in t.events}
    - {"release", "error.execution", "error_execution"}
)


@given(events=st.lists(st.sampled_from([*CHART_EVENTS, "release"]), max_size=60))
def test_only_a_release_with_the_gates_verdict_enters_releasing(events: list) -> None:
    """Any event sequence, with every release carrying a closed verdict (or none)."""
    chart = HandoverChart(CFG, (0.3, 0.0, 0.3), (0.6, 0.0, 0.3))
    closed_verdict = GateVerdict(False, True, True, 0.9, 9.0, True, 9.0, True, 0.05, 0.0)
    for i, event in enumerate(events):
        kwargs: dict[str, Any] = {"cue_direction_xy": (1.0, 0.0), "reason": "test"}
        if event == "release" and i % 2:
            kwargs["verdict"] = closed_verdict
        was_closed = chart.gripper_cmd_closed
        chart.send_at(event, float(i), **kwargs)
        assert chart.state_id != "releasing"
        assert chart.gripper_cmd_closed or not was_closed
