"""The one safe stop: from every operating state to ``stopped``, the arm braking, the gripper
command as it was (closed on a held object, open in a release under way); and the overrun
policy that uses it (one late cycle is ridden out, ``overrun_cycles_max`` in a row stop)."""

from __future__ import annotations

import numpy as np
import pytest
from behaviors_rig import Rig
from test_chart_transitions import PATHS, chart_in

from behaviors.commands import Stop
from behaviors.config import ControllerConfig, SafetyLimits
from behaviors.states import OPERATING, ChartState

#: Operating state -> the gripper command after a stop there (True: closed). Closed wherever
#: the object is held or being grasped; open where a release is under way (releasing,
#: verify: the person holds the object) or after the handover (an empty gripper); open in
#: idle (nothing grasped yet).
GRIPPER_AFTER_STOP = {
    "idle": False,
    "acquire": True,
    "transport": True,
    "transport_paused": True,
    "present": True,
    "approach": True,
    "engaged": True,
    "grab_lapsed": True,
    "slipping": True,
    "releasing": False,
    "verify": False,
    "regrasp": True,
    "retreat": False,  # PATHS' retreat follows a verified handover: the gripper is empty
    "retreat_paused": False,
}


def test_the_table_covers_every_operating_state() -> None:
    assert set(GRIPPER_AFTER_STOP) == {str(s) for s in OPERATING} == set(PATHS)


@pytest.mark.parametrize("state", sorted(GRIPPER_AFTER_STOP))
def test_a_stop_request_in_every_operating_state_stops_and_keeps_the_gripper(state: str) -> None:
    chart = chart_in(state)
    chart.send_at("stop_requested", 100.0, reason="operator")
    motions, load = chart.take_commands()
    assert chart.state_id is ChartState.STOPPED and chart.is_terminated
    assert chart.gripper_cmd_closed is GRIPPER_AFTER_STOP[state]
    assert len(motions) == 1 and isinstance(motions[0], Stop)  # Ruckig brakes, then holds
    assert load is None and chart.deadline is None
    assert chart.stop_reason == "operator"
    assert chart.outcome == ("released" if state in ("retreat", "retreat_paused") else "kept")


def test_a_kept_retreat_stops_with_the_gripper_closed_on_the_object() -> None:
    chart = chart_in("present")
    chart.send_at("present_timeout", 50.0)
    chart.send_at("stop_requested", 51.0, reason="operator")
    assert chart.state_id is ChartState.STOPPED and chart.gripper_cmd_closed is True


def test_the_controller_stops_on_the_next_step_with_the_reason(make_rig: type[Rig]) -> None:
    rig = make_rig(motion_cycles=1000)
    rig.run_until("transport")
    rig.step()
    rig.ctl.request_stop("protective stop")
    rig.ctl.request_stop("SIGINT")  # the first reason stands
    out = rig.step()
    assert out.state == "stopped" and out.done and out.events_sent == ("stop_requested",)
    assert out.stop_reason == "protective stop" and out.fault_reason is None
    assert out.gripper_cmd_closed is True and isinstance(out.motion, Stop)
    later = rig.run(0.5)
    assert all(o.state == "stopped" and o.gripper_cmd_closed and o.motions == () for o in later)


def test_a_fault_on_the_same_cycle_wins_over_the_stop(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_present()
    rig.ctl.request_stop("operator")
    out = rig.step(held_mass_kg=float("nan"))
    assert out.state == "fault" and out.gripper_cmd_closed is True


def test_a_stop_after_the_end_changes_nothing(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_present()
    rig.step(held_mass_kg=float("nan"))  # fault: final
    rig.ctl.request_stop("operator")
    out = rig.step()
    assert out.state == "fault" and out.stop_reason is None


def test_a_stop_mid_release_does_not_close_the_gripper_again(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_engaged()
    assert rig.run_until("releasing", max_s=0.5, held_mass_kg=0.2).gripper_cmd_closed is False
    rig.ctl.request_stop("operator")
    out = rig.step()
    assert out.state == "stopped" and out.gripper_cmd_closed is False


def test_one_late_cycle_is_ridden_out(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_present()
    for _ in range(5):
        assert rig.step(cycle_overrun=True).state == "present"
        rig.step()
    assert rig.state == "present"


@pytest.mark.parametrize("limit", [2, 3])
def test_overrun_cycles_max_late_cycles_in_a_row_stop_safely(
    make_rig: type[Rig], limit: int
) -> None:
    rig = make_rig(ControllerConfig(safety=SafetyLimits(overrun_cycles_max=limit)))
    rig.to_engaged()
    outs = [rig.step(cycle_overrun=True) for _ in range(limit)]
    assert all(o.state == "engaged" for o in outs[:-1])
    last = outs[-1]
    assert last.state == "stopped" and last.outcome == "kept"
    assert last.stop_reason == f"overrun: {limit} late cycles in a row"
    assert last.gripper_cmd_closed is True and isinstance(last.motion, Stop)


def test_the_shipped_policy_rides_out_one_late_cycle_and_stops_on_two() -> None:
    from handover.episode import load_controller_config

    assert load_controller_config(None).safety.overrun_cycles_max == 2


def test_an_event_that_finds_the_chart_moved_waits_one_cycle(make_rig: type[Rig]) -> None:
    """At most one chart event per cycle: the second waits for the next cycle, in order."""
    rig = make_rig()
    rig.to_engaged()
    from perception.gestures import Gesture

    out = rig.revise(Gesture.GRAB, Gesture.TOUCH)
    assert out.events_sent == ("grab_ended",)
    out = rig.step(force_contact_base_n=np.array([1.0, 0.0, 0.0]))
    assert out.events_sent == ("touch",) and out.state == "slipping"
