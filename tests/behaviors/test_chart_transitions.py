"""Every transition of the handover chart, driven by events: the state reached and the commands.

The chart is driven directly, without the controller, with the test kit
(:mod:`behaviors.testing`): ``chart_in`` reaches each test's source state along the kit's
event paths, ``send`` sends one event and returns what the transition leaves for the loop.
"""

from __future__ import annotations

import pytest

from behaviors.chart import Deadline, HandoverChart
from behaviors.commands import Hold, MoveTo, Resume, Stop
from behaviors.config import BumpConfig, ControllerConfig, CueConfig, Timeouts
from behaviors.testing import EVENT_PATHS, chart_in, gate_verdict, send
from behaviors.testing import HANDOVER_M as HANDOVER
from behaviors.testing import HOME_M as HOME


def test_starts_idle_with_the_gripper_open_and_no_commands() -> None:
    chart = HandoverChart(ControllerConfig(), HOME, HANDOVER)
    assert chart.state_id == "idle"
    assert chart.gripper_cmd_closed is False
    assert chart.take_commands() == ((), None)


def test_start_closes_the_gripper_and_arms_the_acquire_deadline() -> None:
    chart = chart_in("idle")
    send(chart, "start", 2.0)
    assert chart.state_id == "acquire"
    assert chart.gripper_cmd_closed is True
    assert chart.deadline == Deadline("acquire", "acquire_timeout", 2.0 + 3.0)


def test_object_held_carries_the_object_to_the_handover_pose() -> None:
    chart = chart_in("acquire")
    motions, load = send(chart, "object_held")
    assert chart.state_id == "transport"
    assert motions == (MoveTo(HANDOVER, "transport"),)
    assert load == "with_object"


def test_acquire_timeout_is_a_fault_that_keeps_the_gripper_closed() -> None:
    chart = chart_in("acquire")
    motions, _ = send(chart, "acquire_timeout")
    assert chart.state_id == "fault" and chart.is_terminated
    assert chart.gripper_cmd_closed is True
    assert chart.outcome == "fault" and chart.fault_reason == "acquire_timeout"
    assert isinstance(motions[-1], Stop)


@pytest.mark.parametrize(
    ("moving", "paused"), [("transport", "transport_paused"), ("retreat", "retreat_paused")]
)
def test_bump_holds_the_motion_and_contact_cleared_resumes_it(moving: str, paused: str) -> None:
    chart = chart_in(moving)
    motions, _ = send(chart, "bump")
    assert chart.state_id == paused
    assert motions == (Hold("bump 1"),)
    motions, _ = send(chart, "contact_cleared")
    assert chart.state_id == moving
    assert motions == (Resume("contact ended"),)


@pytest.mark.parametrize(("moving", "outcome"), [("transport", "kept"), ("retreat", "released")])
def test_the_third_bump_in_one_motion_aborts_to_a_safe_hold(moving: str, outcome: str) -> None:
    chart = chart_in(moving)
    for _ in range(2):
        send(chart, "bump")
        send(chart, "contact_cleared")
    motions, _ = send(chart, "bump")
    assert chart.state_id == "safe_hold" and chart.is_terminated
    # This retreat follows a verified handover: what it holds is nothing.
    assert chart.outcome == outcome
    assert motions == (Stop("safe hold: too many bumps"),)


@pytest.mark.parametrize(("moving", "outcome"), [("transport", "kept"), ("retreat", "released")])
def test_a_pause_whose_contact_never_clears_ends_in_a_safe_hold(moving: str, outcome: str) -> None:
    config = ControllerConfig(timeouts=Timeouts(paused_s=12.0))
    chart = chart_in(moving, config)
    send(chart, "bump", t_s=50.0)
    assert chart.deadline == Deadline(f"{moving}_paused", "pause_timeout", 62.0)
    motions, _ = send(chart, "pause_timeout", t_s=62.0)
    assert chart.state_id == "safe_hold" and chart.is_terminated
    # After a handover the retreat's gripper is empty: the object was given, not kept.
    assert chart.outcome == outcome
    assert motions == (Stop("safe hold: contact did not clear"),)
    assert chart.gripper_cmd_closed is (moving == "transport")


def test_a_pause_that_clears_in_time_resumes_and_its_deadline_no_longer_applies() -> None:
    chart = chart_in("transport")
    send(chart, "bump", t_s=50.0)
    send(chart, "contact_cleared", t_s=51.0)
    assert chart.state_id == "transport"
    assert chart.deadline is not None and chart.deadline.state == "transport_paused"


def test_bump_limit_follows_the_configuration() -> None:
    chart = chart_in("transport", ControllerConfig(bump=BumpConfig(max_bumps=1)))
    send(chart, "bump")
    assert chart.state_id == "safe_hold"


def test_arrival_at_the_handover_pose_presents_and_asks_for_a_rezero() -> None:
    chart = chart_in("transport")
    motions, _ = send(chart, "arrived", 10.0)
    assert chart.state_id == "present"
    assert motions == ()
    assert chart.rezero_pending is True
    assert chart.deadline == Deadline("present", "present_timeout", 10.0 + 20.0)


def test_tap_moves_the_handover_pose_one_step_towards_the_tap() -> None:
    chart = chart_in("present")
    motions, _ = send(chart, "tap", cue_direction_xy=(0.0, -2.0))
    assert chart.state_id == "approach"
    assert motions == (MoveTo((0.6, -0.05, 0.3), "come closer (cue 1)"),)
    assert chart.gripper_cmd_closed is True


def test_taps_beyond_the_cue_limit_are_ignored() -> None:
    chart = chart_in("present", ControllerConfig(cue=CueConfig(max_cues=2)))
    for _ in range(2):
        send(chart, "tap", cue_direction_xy=(1.0, 0.0))
        send(chart, "arrived")
    motions, _ = send(chart, "tap", cue_direction_xy=(1.0, 0.0))
    assert chart.state_id == "present"
    assert motions == ()
    assert chart.handover_position_m == pytest.approx((0.7, 0.0, 0.3))


def test_cues_do_not_restart_the_present_timeout() -> None:
    chart = chart_in("present")
    deadline = chart.deadline
    assert deadline is not None
    send(chart, "tap", deadline.t_s - 1.0, cue_direction_xy=(1.0, 0.0))
    assert chart.deadline == Deadline("approach", "present_timeout", deadline.t_s)
    send(chart, "arrived", deadline.t_s - 0.5)
    assert chart.deadline == Deadline("present", "present_timeout", deadline.t_s)


def test_arrival_after_a_cue_presents_again() -> None:
    chart = chart_in("approach")
    send(chart, "arrived")
    assert chart.state_id == "present"


@pytest.mark.parametrize("source", ["present", "grab_lapsed", "slipping"])
def test_grab_engages_without_moving(source: str) -> None:
    chart = chart_in(source)
    motions, _ = send(chart, "grab")
    assert chart.state_id == "engaged"
    assert motions == ()
    assert chart.gripper_cmd_closed is True


def test_grab_while_moving_closer_stops_the_arm() -> None:
    chart = chart_in("approach")
    motions, _ = send(chart, "grab")
    assert chart.state_id == "engaged"
    assert motions == (Stop("grabbed while moving closer"),)


def test_grab_ended_waits_the_grace_time() -> None:
    chart = chart_in("engaged")
    send(chart, "grab_ended", 50.0)
    assert chart.state_id == "grab_lapsed"
    assert chart.deadline is not None
    assert (chart.deadline.state, chart.deadline.event) == ("grab_lapsed", "grace_elapsed")
    assert chart.deadline.t_s == pytest.approx(50.2)
    assert chart.gripper_cmd_closed is True


@pytest.mark.parametrize("event", ["slip", "touch"])
def test_slip_or_touch_after_the_grab_keeps_holding(event: str) -> None:
    chart = chart_in("grab_lapsed")
    motions, _ = send(chart, event)
    assert chart.state_id == "slipping"
    assert chart.gripper_cmd_closed is True and motions == ()


def test_grace_elapsed_means_the_person_let_go() -> None:
    chart = chart_in("grab_lapsed")
    send(chart, "grace_elapsed")
    assert chart.state_id == "present"


def test_contact_ended_while_slipping_presents_again() -> None:
    chart = chart_in("slipping")
    send(chart, "contact_ended")
    assert chart.state_id == "present"
    assert chart.gripper_cmd_closed is True


@pytest.mark.parametrize("source", ["present", "approach"])
def test_present_timeout_retreats_with_the_object(source: str) -> None:
    chart = chart_in(source)
    motions, load = send(chart, "present_timeout")
    assert chart.state_id == "retreat"
    assert motions == (MoveTo(HOME, "retreat: no grab within the present timeout"),)
    assert load is None and chart.gripper_cmd_closed is True
    send(chart, "arrived")
    assert chart.state_id == "done" and chart.outcome == "kept"


def test_release_opens_the_gripper_only_on_the_gatesgate_verdict() -> None:
    chart = chart_in("engaged")
    send(chart, "release", verdict=gate_verdict(False))
    assert chart.state_id == "engaged" and chart.gripper_cmd_closed is True
    send(chart, "release")
    assert chart.state_id == "engaged" and chart.gripper_cmd_closed is True
    send(chart, "release", 60.0, verdict=gate_verdict(True))
    assert chart.state_id == "releasing"
    assert chart.gripper_cmd_closed is False
    assert chart.deadline == Deadline("releasing", "release_timeout", 61.5)


@pytest.mark.parametrize("event", ["gripper_opened", "release_timeout"])
def test_opened_or_timed_out_release_verifies_the_load(event: str) -> None:
    chart = chart_in("releasing")
    send(chart, event, 70.0)
    assert chart.state_id == "verify"
    assert chart.deadline == Deadline("verify", "load_remains", 71.0)
    assert chart.gripper_cmd_closed is False


def test_load_left_retreats_empty_handed_and_ends_released() -> None:
    chart = chart_in("verify")
    motions, load = send(chart, "load_left")
    assert chart.state_id == "retreat"
    assert motions == (MoveTo(HOME, "retreat: object handed over"),)
    assert load == "gripper_only"
    send(chart, "arrived")
    assert chart.state_id == "done" and chart.outcome == "released"


def test_load_remains_closes_again_and_presents() -> None:
    chart = chart_in("verify")
    send(chart, "load_remains", 80.0)
    assert chart.state_id == "regrasp"
    assert chart.gripper_cmd_closed is True
    assert chart.deadline == Deadline("regrasp", "regrasp_timeout", 81.5)
    send(chart, "gripper_closed")
    assert chart.state_id == "present"


def test_regrasp_timeout_is_a_fault_with_the_gripper_closed() -> None:
    chart = chart_in("regrasp")
    send(chart, "regrasp_timeout")
    assert chart.state_id == "fault" and chart.gripper_cmd_closed is True


@pytest.mark.parametrize("state", sorted(EVENT_PATHS))
def test_fault_from_any_state_stops_and_never_opens(state: str) -> None:
    chart = chart_in(state)
    released = chart.object_released
    before = chart.gripper_cmd_closed
    motions, _ = send(chart, "fault_detected", reason="non_finite: raw wrench")
    assert chart.state_id == "fault" and chart.is_terminated
    assert chart.outcome == "fault" and chart.fault_reason == "non_finite: raw wrench"
    assert motions == (Stop("fault: non_finite: raw wrench"),)
    assert chart.gripper_cmd_closed is (True if not released else before)
    assert not (before and not chart.gripper_cmd_closed)


class FailingCueChart(HandoverChart):
    """A chart whose come-closer action raises, to test error.execution routing."""

    def move_closer(self, cue_direction_xy: object = None) -> None:
        raise RuntimeError("IK exploded")


def test_an_exception_in_an_action_routes_error_execution_to_fault() -> None:
    chart = FailingCueChart(ControllerConfig(), HOME, HANDOVER)
    for i, (event, kwargs) in enumerate(EVENT_PATHS["present"]):
        chart.send_at(event, float(i), **kwargs)
    chart.send_at("tap", 10.0, cue_direction_xy=(1.0, 0.0))
    assert chart.state_id == "fault"
    assert chart.fault_reason == "exception: RuntimeError('IK exploded')"
    assert chart.gripper_cmd_closed is True


def test_an_invalid_cue_direction_faults_instead_of_moving() -> None:
    chart = chart_in("present")
    motions, _ = send(chart, "tap", cue_direction_xy=(0.0, 0.0))
    assert chart.state_id == "fault"
    assert not any(isinstance(m, MoveTo) for m in motions)


def test_events_a_state_does_not_handle_are_ignored() -> None:
    chart = chart_in("present")
    for event in ("bump", "release", "load_left", "gripper_opened", "slip", "touch"):
        send(chart, event)
        assert chart.state_id == "present"


@pytest.mark.parametrize("final", ["done", "safe_hold", "fault"])
def test_final_states_ignore_every_event(final: str) -> None:
    chart = chart_in("retreat")
    if final == "done":
        send(chart, "arrived")
    elif final == "safe_hold":
        chart = chart_in("retreat", ControllerConfig(bump=BumpConfig(max_bumps=1)))
        send(chart, "bump")
    else:
        send(chart, "fault_detected", reason="x")
    closed = chart.gripper_cmd_closed
    for event in ("start", "grab", "release", "fault_detected", "load_remains"):
        send(chart, event, verdict=gate_verdict(True))
    assert chart.state_id == final and chart.gripper_cmd_closed is closed


def test_bad_positions_are_refused() -> None:
    with pytest.raises(ValueError, match="handover_position_m"):
        HandoverChart(ControllerConfig(), HOME, (0.6, float("nan"), 0.3))
    with pytest.raises(ValueError, match="home_position_m"):
        HandoverChart(ControllerConfig(), (0.3, 0.1), HANDOVER)


def test_grab_ended_while_opening_verifies_at_once() -> None:
    chart = chart_in("releasing")
    send(chart, "grab_ended", 90.0)
    assert chart.state_id == "verify"
    assert chart.gripper_cmd_closed is False
    assert chart.deadline == Deadline("verify", "load_remains", 91.0)
