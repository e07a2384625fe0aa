"""The controller turns per-cycle readings into chart events and commands for the loop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from behaviors_rig import HANDOVER_M, HOME_M, PAYLOAD_KG, Rig

from behaviors.commands import Hold, MoveTo, Resume, Stop
from behaviors.config import ControllerConfig, Timeouts
from behaviors.controller import ControllerOutputs
from perception.gestures import Gesture, GestureEvent


def test_first_step_starts_and_closes_the_gripper(make_rig: type[Rig]) -> None:
    rig = make_rig()
    out = rig.step()
    assert out.events_sent == ("start",)
    assert out.state == "acquire" and out.gripper_cmd_closed is True
    assert out.outcome is None and out.done is False


def test_acquire_waits_for_the_held_mass_and_learns_it(make_rig: type[Rig]) -> None:
    rig = make_rig()
    out = rig.run_until("transport")
    # the rig's gripper reports closed from t = 0.004 s; the mass must stay plausible for
    # settle_s (0.2 s, the estimate's filter settles), then is averaged over another settle_s
    assert out.t_s == pytest.approx(0.004 + 0.4, abs=1e-9)
    assert out.expected_mass_kg == pytest.approx(PAYLOAD_KG)
    assert out.load_changed == "with_object"
    assert out.motions == (MoveTo(HANDOVER_M, "transport"),)


def test_the_learned_mass_ignores_the_estimates_rise(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.step()
    rig.run(0.1, held_mass_kg=0.3)  # the estimate still rising towards 0.5 kg
    out = rig.run_until("transport", held_mass_kg=0.5)
    assert out.expected_mass_kg == pytest.approx(0.5)


def test_an_empty_grasp_times_out_into_a_fault(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.object_in_gripper = False
    out = rig.run_until("fault", max_s=3.5)
    assert out.t_s == pytest.approx(3.0)
    assert out.fault_reason == "acquire_timeout" and out.gripper_cmd_closed is True


def test_a_mass_far_from_the_identified_payload_is_not_a_grasp(make_rig: type[Rig]) -> None:
    rig = make_rig()
    outs = rig.run(1.0, expected_mass_kg=2.0)
    assert {o.state for o in outs} == {"acquire"}


def test_arrival_needs_the_motion_to_finish(make_rig: type[Rig]) -> None:
    rig = make_rig(motion_cycles=50)
    rig.run_until("transport")
    out = rig.run_until("present")
    assert out.events_sent == ("arrived",)
    moved = [o for o in rig.outputs if o.state == "transport"]
    assert len(moved) == 50


def test_contact_onset_during_transport_holds_then_resumes(make_rig: type[Rig]) -> None:
    rig = make_rig(motion_cycles=2000)
    rig.run_until("transport")
    out = rig.onset(Gesture.TOUCH)
    assert out.state == "transport_paused" and out.motions == (Hold("bump 1"),)
    rig.run(1.0)
    assert rig.state == "transport_paused"  # still touching
    last_contact_s = rig.last.t_s
    rig.offset(Gesture.TOUCH)
    out = rig.run_until("transport")
    assert out.motions == (Resume("contact ended"),)
    assert out.t_s - last_contact_s == pytest.approx(0.5, abs=1e-9)


def test_a_transport_held_for_a_contact_that_never_ends_stops_in_a_safe_hold(
    make_rig: type[Rig],
) -> None:
    rig = make_rig(ControllerConfig(timeouts=Timeouts(paused_s=2.0)), motion_cycles=5000)
    rig.run_until("transport")
    paused = rig.onset(Gesture.TOUCH)  # and the person (or a stuck reading) never lets go
    assert paused.state == "transport_paused"
    out = rig.run_until("safe_hold", max_s=3.0)
    assert out.t_s - paused.t_s == pytest.approx(2.0, abs=1e-9)
    assert out.done and out.outcome == "kept"
    assert out.gripper_cmd_closed is True and out.motion == Stop("safe hold: contact did not clear")


def test_force_above_the_bump_level_is_a_bump(make_rig: type[Rig]) -> None:
    rig = make_rig(motion_cycles=2000)
    rig.run_until("transport")
    rig.force_contact_base_n = np.array([0.0, 0.0, 7.9])
    rig.run(0.1)
    assert rig.state == "transport"
    rig.force_contact_base_n = np.array([0.0, 0.0, 8.1])
    out = rig.step()
    assert out.state == "transport_paused"
    rig.force_contact_base_n = np.array([0.0, 0.0, 3.5])  # below the bump level, above clear
    rig.run(1.0)
    assert rig.state == "transport_paused"
    rig.force_contact_base_n = np.zeros(3)
    rig.run_until("transport", max_s=0.6)


def test_a_revised_gesture_is_not_a_new_bump(make_rig: type[Rig]) -> None:
    rig = make_rig(motion_cycles=5000)
    rig.run_until("transport")
    rig.onset(Gesture.TAP)
    rig.revise(Gesture.TAP, Gesture.TOUCH)
    rig.offset(Gesture.TOUCH)
    rig.run_until("transport")
    assert rig.sent().count("bump") == 1
    assert rig.ctl.chart.bumps == 1


def test_three_bumps_in_transport_abort_to_a_safe_hold(make_rig: type[Rig]) -> None:
    rig = make_rig(motion_cycles=5000)
    rig.run_until("transport")
    for _ in range(2):
        rig.onset(Gesture.TAP)
        rig.offset(Gesture.TAP)
        rig.run_until("transport")
    out = rig.onset(Gesture.TAP)
    assert out.state == "safe_hold" and out.done and out.outcome == "kept"
    assert out.gripper_cmd_closed is True and isinstance(out.motion, Stop)


def test_present_rezeroes_once_when_still_and_untouched(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_present()
    rig.active = Gesture.TOUCH
    assert not any(o.rezero_bias for o in rig.run(1.0))
    rig.active = Gesture.NO_CONTACT
    rig.force_contact_base_n = np.array([0.0, 0.0, 2.5])
    assert not any(o.rezero_bias for o in rig.run(0.5))
    rig.force_contact_base_n = np.zeros(3)
    outs = rig.run(1.0)
    assert [o.rezero_bias for o in outs].count(True) == 1
    assert outs[0].rezero_bias  # settle time already passed


def test_rezero_waits_for_the_settle_time(make_rig: type[Rig]) -> None:
    rig = make_rig()
    entered = rig.to_present().t_s
    first = next(o for o in rig.run(1.0) if o.rezero_bias)
    assert first.t_s - entered == pytest.approx(0.3, abs=0.003)


def test_a_tap_moves_the_pose_towards_where_it_came_from(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_present()
    rig.onset(Gesture.TAP)
    rig.force_contact_base_n = np.array([0.0, -2.0, 0.0])  # pushed towards -y: the person is at +y
    rig.step()
    rig.force_contact_base_n = np.zeros(3)
    out = rig.offset(Gesture.TAP)
    assert out.state == "approach"
    assert out.motions == (MoveTo((0.6, 0.05, 0.3), "come closer (cue 1)"),)


def test_a_faint_tap_moves_towards_the_person_side(make_rig: type[Rig]) -> None:
    rig = make_rig(ControllerConfig(person_direction_xy=(0.0, -1.0)))
    rig.to_present()
    rig.onset(Gesture.TAP)
    out = rig.offset(Gesture.TAP)
    assert out.motions == (MoveTo((0.6, -0.05, 0.3), "come closer (cue 1)"),)


def test_without_a_side_a_faint_tap_moves_away_from_the_base(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_present()
    rig.onset(Gesture.TAP)
    out = rig.offset(Gesture.TAP)
    assert out.motions == (MoveTo((0.65, 0.0, 0.3), "come closer (cue 1)"),)


def test_a_tap_revised_into_a_touch_is_no_cue(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_present()
    rig.onset(Gesture.TAP)
    rig.revise(Gesture.TAP, Gesture.TOUCH)
    rig.run(0.2)
    rig.offset(Gesture.TOUCH)
    assert rig.state == "present"
    assert "tap" not in rig.sent()


def test_at_most_three_cues(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_present()
    for _ in range(5):
        rig.onset(Gesture.TAP)
        rig.offset(Gesture.TAP)
        rig.run_until("present", max_s=1.0)
    moves = [m for o in rig.outputs for m in o.motions if isinstance(m, MoveTo)]
    assert [m.position_base_m for m in moves[1:]] == [
        pytest.approx((0.6 + 0.05 * k, 0.0, 0.3)) for k in (1, 2, 3)
    ]


def test_grab_engages_and_reports_the_gate(make_rig: type[Rig]) -> None:
    rig = make_rig()
    out = rig.to_engaged()
    assert out.state == "engaged"
    assert out.gate is not None and out.gate.grab_held and not out.gate.release


def test_pull_releases_after_the_dwell_time(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_engaged()
    outs = rig.ramp_force([3.5, 0.0, 0.0])  # away from the base (+x at the pose)
    outs.append(rig.run_until("releasing", max_s=0.5))
    start = next(o.t_s for o in outs if o.gate is not None and o.gate.pull_reached)
    out = outs[-1]
    assert out.t_s - start == pytest.approx(ControllerConfig().gate.dwell_s, abs=1e-9)
    assert out.gripper_cmd_closed is False
    assert out.gate is not None and out.gate.pull_reached and out.gate.release


def test_a_push_from_below_that_lifts_the_object_does_not_release(make_rig: type[Rig]) -> None:
    # A touch from below and towards the robot, named a grab by the detector: it lifts the
    # object by 3 N (share 0.6) while pressing it into the gripper with 3 N.
    # The hand builds its push and its lift together (as a touch's force rises).
    rig = make_rig()
    rig.to_engaged()
    lifted_kg = PAYLOAD_KG - 3.0 / 9.81
    outs = []
    n = 25  # 50 ms
    for k in range(1, n + 1):
        rig.force_contact_base_n = np.array([-3.0, 0.0, 3.0]) * (k / n)
        outs.append(rig.step(held_mass_kg=PAYLOAD_KG - 3.0 / 9.81 * k / n))
    outs += rig.run(1.0, held_mass_kg=lifted_kg)
    assert {o.state for o in outs} == {"engaged"}
    gate = outs[-1].gate
    assert gate is not None and gate.lift_n > 2.5 and not gate.load_share_reached
    # The same lift without the push is a take (as soon as the push falls under half of it).
    outs = rig.ramp_force([0.0, 0.0, 3.0], held_mass_kg=lifted_kg)
    outs += rig.run(0.5, held_mass_kg=lifted_kg)
    released = next(o for o in outs if o.state == "releasing")
    assert released.gate is not None and released.gate.load_share_reached


def _carry(rig: Rig, start_n: float, end_n: float, duration_s: float) -> list[ControllerOutputs]:
    """Move the upward force the person applies (what the held-mass estimate loses) linearly
    from ``start_n`` to ``end_n`` [N] over ``duration_s``."""
    outs: list[ControllerOutputs] = []
    n = round(duration_s / 0.002)
    for k in range(1, n + 1):
        up_n = start_n + (end_n - start_n) * k / n
        outs.append(rig.step(held_mass_kg=rig.payload_kg - up_n / 9.81))
    return outs


def test_a_lift_under_the_floor_that_rises_at_a_takes_pace_releases(make_rig: type[Rig]) -> None:
    # 1.5 N in 0.075 s (20 N/s): under the 2 N floor, but a take's pace.
    rig = make_rig()
    rig.to_engaged()
    outs = _carry(rig, 0.0, 1.5, 0.075)
    outs += rig.run(0.2, held_mass_kg=PAYLOAD_KG - 1.5 / 9.81)
    released = next(o for o in outs if o.state == "releasing")
    gate = released.gate
    assert gate is not None and gate.load_share_reached and gate.lift_n < 2.0
    assert gate.lift_rise_n >= rig.config.gate.fast_rise_n


def test_a_grip_swinging_up_at_13_n_per_s_is_no_fast_take(make_rig: type[Rig]) -> None:
    # Seed 8's firmest grips: a 13-15 N grip's wobble swings the lift from -0.5 N to
    # 1.1-1.6 N at 12-13 N/s before any take. The shipped 15.5 N/s fast take does not open the
    # gripper on it; 12.5 N/s (0.5 N in 40 ms) would.
    def swing(rig: Rig) -> list[ControllerOutputs]:
        rig.to_engaged()
        outs = rig.run(0.3, held_mass_kg=PAYLOAD_KG + 0.5 / 9.81)  # pressed down 0.5 N
        outs += _carry(rig, -0.5, 1.3, 0.14)  # 1.8 N in 0.14 s: 12.9 N/s
        return outs + rig.run(0.3, held_mass_kg=PAYLOAD_KG - 1.3 / 9.81)

    assert {o.state for o in swing(make_rig())} == {"engaged"}
    rig = make_rig()
    slower = replace(rig.config.gate, fast_rise_n=0.5)
    assert "releasing" in {o.state for o in swing(make_rig(replace(rig.config, gate=slower)))}


def test_a_lift_that_drifts_up_slowly_needs_the_full_floor(make_rig: type[Rig]) -> None:
    # A grip's wobble: 1.8 N over 0.6 s (3 N/s), then held: never 0.6 N in 0.1 s.
    rig = make_rig()
    rig.to_engaged()
    outs = _carry(rig, 0.0, 1.8, 0.6)
    outs += rig.run(1.0, held_mass_kg=PAYLOAD_KG - 1.8 / 9.81)
    assert {o.state for o in outs} == {"engaged"}
    # With the fast take switched off, the same quick 1.3 N does not release either.
    off = replace(rig.config.gate, fast_window_s=0.0)
    rig = make_rig(replace(rig.config, gate=off))
    rig.to_engaged()
    outs = _carry(rig, 0.0, 1.3, 0.1) + rig.run(0.5, held_mass_kg=PAYLOAD_KG - 1.3 / 9.81)
    assert {o.state for o in outs} == {"engaged"}


def test_a_take_is_not_held_back_by_a_grip_wandering_towards_the_robot(
    make_rig: type[Rig],
) -> None:
    # The grip's net force wanders 1.3 N towards the robot (over max_push_n) while the taker
    # lifts 3.5 N straight up over 0.6 s (too slow for the fast take).
    def take(rig: Rig) -> list[ControllerOutputs]:
        rig.to_engaged()
        outs = rig.ramp_force([-1.3, 0.0, 0.0])
        outs += _carry(rig, 0.0, 3.5, 0.6)
        return outs + rig.run(1.0, held_mass_kg=PAYLOAD_KG - 3.5 / 9.81)

    rig = make_rig()
    released = next(o for o in take(rig) if o.state == "releasing")
    gate = released.gate
    assert gate is not None and gate.load_share_reached
    assert gate.pull_n == pytest.approx(-1.3)
    assert gate.lift_n >= 1.3 / rig.config.gate.max_push_per_lift  # the push under half the lift
    # With max_push_n alone the wander holds the take back for as long as it lasts.
    alone = replace(rig.config.gate, max_push_per_lift=0.0)
    rig = make_rig(replace(rig.config, gate=alone))
    assert {o.state for o in take(rig)} == {"engaged"}


def test_a_grip_pushing_a_light_object_up_beyond_its_weight_is_no_take(
    make_rig: type[Rig],
) -> None:
    # Person 1835 of seed 7 and the tuner's recommended 1.5 N floor: a 14.6 N squeeze on a
    # 0.145 kg object (1.42 N) wobbles 1.2 N upward within the onset window after the grab
    # is named, then 2.7 N (1.9x the weight) within 0.3 s, before the person takes anything.
    light_kg = 0.145
    gate = replace(ControllerConfig().gate, min_lift_n=1.5)

    def wobble(rig: Rig) -> list[ControllerOutputs]:
        rig.to_engaged(settle=False)
        outs = _carry(rig, 0.0, 1.2, 0.15)  # within the onset window: the squeeze builds
        outs += _carry(rig, 1.2, 2.7, 0.3)
        return outs + rig.run(1.0, held_mass_kg=light_kg - 2.7 / 9.81)

    rig = make_rig(replace(ControllerConfig(), gate=gate), payload_kg=light_kg)
    outs = wobble(rig)
    assert {o.state for o in outs} == {"engaged"}
    verdict = outs[-1].gate
    assert verdict is not None and not verdict.load_share_reached
    limit_n = gate.max_carry_per_weight * light_kg * 9.81
    assert verdict.lift_n == pytest.approx(limit_n - 1.0)  # 1.2 x the weight, less the onset
    # Credited whole, the same reading lifts 1.7 N since the onset: the gate opened on it.
    unlimited = replace(gate, max_carry_per_weight=float("inf"))
    rig = make_rig(replace(ControllerConfig(), gate=unlimited), payload_kg=light_kg)
    released = next(o for o in wobble(rig) if o.state == "releasing")
    assert released.gate is not None and released.gate.lift_n >= gate.min_lift_n


def test_a_take_of_the_whole_weight_of_a_light_object_still_releases(
    make_rig: type[Rig],
) -> None:
    # 0.3 kg (2.94 N) carried whole over 0.6 s: within the limit, over the 2 N floor.
    rig = make_rig(payload_kg=0.3)
    rig.to_engaged()
    outs = _carry(rig, 0.0, 0.3 * 9.81, 0.6) + rig.run(0.5, held_mass_kg=0.0)
    released = next(o for o in outs if o.state == "releasing")
    assert released.gate is not None and released.gate.load_share_reached


def test_a_grab_lost_for_less_than_the_grace_time_keeps_its_onset(make_rig: type[Rig]) -> None:
    # Person 1910 of seed 7: a gentle grip the detector lost for 86 ms just as the take began.
    # Back in engaged, a fresh onset would have discounted the take's own first newton.
    rig = make_rig()
    rig.to_engaged()  # the grip settled: no lift at the onset
    outs = _carry(rig, 0.0, 0.4, 0.1)  # the take begins
    rig.offset(Gesture.GRAB)
    outs += _carry(rig, 0.4, 0.8, 0.05)
    assert rig.state == "grab_lapsed"
    rig.onset(Gesture.GRAB)
    assert rig.state == "engaged"
    outs += _carry(rig, 0.8, 2.3, 0.7)  # under the fast take's pace
    outs += rig.run(0.2, held_mass_kg=PAYLOAD_KG - 2.3 / 9.81)
    released = next(o for o in outs if o.state == "releasing")
    assert released.gate is not None and released.gate.lift_n >= rig.config.gate.min_lift_n
    # A grab that lapsed for good (the grace elapsed) is a new contact with a new onset.
    rig = make_rig()
    rig.to_engaged()
    rig.offset(Gesture.GRAB)
    rig.run_until("present", max_s=0.5)
    rig.onset(Gesture.GRAB)
    outs = _carry(rig, 0.0, 0.8, 0.15)  # within the new onset window
    outs += _carry(rig, 0.8, 2.3, 0.7) + rig.run(0.5, held_mass_kg=PAYLOAD_KG - 2.3 / 9.81)
    assert {o.state for o in outs} == {"engaged"}
    gate = outs[-1].gate
    assert gate is not None and gate.lift_n < rig.config.gate.min_lift_n
    # the onset: the highest reading of its 0.2 s window, 50 ms into the take's rise
    assert gate.lift_n == pytest.approx(2.3 - (0.8 + 1.5 * 0.05 / 0.7), abs=0.01)


def test_pull_towards_the_robot_does_not_release(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_engaged()
    rig.force_contact_base_n = np.array([-6.0, 0.0, 0.0])
    outs = rig.run(1.0)
    assert {o.state for o in outs} == {"engaged"}
    assert all(o.gripper_cmd_closed for o in outs)


def test_load_share_releases(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_engaged()
    out = rig.run_until("releasing", max_s=0.5, held_mass_kg=0.25)  # person carries half
    assert out.gate is not None and out.gate.load_share_reached
    assert out.gate.load_share == pytest.approx(0.5)


def test_a_condition_that_breaks_restarts_the_dwell(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_engaged()
    dwell_s = ControllerConfig().gate.dwell_s
    for _ in range(5):
        rig.run(dwell_s - 0.01, held_mass_kg=0.25)  # half the weight, not quite long enough
        rig.step()
    assert rig.state == "engaged"
    rig.run_until("releasing", max_s=dwell_s + 0.01, held_mass_kg=0.25)


def test_force_without_an_active_grab_never_releases(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_engaged()
    rig.active = Gesture.SLIP  # the detector's state says slip though no event came
    outs = rig.run(1.0, held_mass_kg=0.0, force_contact_base_n=np.array([6.0, 0.0, 0.0]))
    assert {o.state for o in outs} == {"engaged"}
    assert all(o.gate is not None and not o.gate.grab_held for o in outs)


def test_let_go_returns_to_present_after_the_grace_time(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_engaged()
    t_off = rig.offset(Gesture.GRAB).t_s
    out = rig.run_until("present", max_s=0.5)
    assert out.t_s - t_off == pytest.approx(0.2, abs=0.003)


def test_a_new_grab_within_the_grace_time_stays_engaged(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_engaged()
    rig.offset(Gesture.GRAB)
    rig.run(0.1)
    rig.onset(Gesture.GRAB)
    outs = rig.run(0.5)
    assert {o.state for o in outs} == {"engaged"}


def test_slip_after_the_grab_keeps_holding_until_contact_ends(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_engaged()
    out = rig.revise(Gesture.GRAB, Gesture.SLIP)
    # One chart event per cycle: the slip the revision brings goes on the next cycle.
    assert out.events_sent == ("grab_ended",) and out.state == "grab_lapsed"
    out = rig.step()
    assert out.events_sent == ("slip",) and out.state == "slipping"
    outs = rig.run(1.0, held_mass_kg=0.0, force_contact_base_n=np.array([6.0, 0.0, 0.0]))
    assert {o.state for o in outs} == {"slipping"}
    assert all(o.gripper_cmd_closed for o in outs)
    out = rig.offset(Gesture.SLIP)
    assert out.state == "present"


def test_slip_then_grab_engages_again(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_engaged()
    rig.revise(Gesture.GRAB, Gesture.SLIP)
    rig.step()  # the slip, held back a cycle (one chart event per cycle)
    out = rig.revise(Gesture.SLIP, Gesture.GRAB)
    assert out.state == "engaged"


def test_no_grab_within_the_present_timeout_retreats_and_keeps(make_rig: type[Rig]) -> None:
    rig = make_rig()
    entered = rig.to_present().t_s
    out = rig.run_until("retreat", max_s=21.0)
    assert out.t_s - entered == pytest.approx(20.0, abs=0.003)
    assert out.motions == (MoveTo(HOME_M, "retreat: no grab within the present timeout"),)
    out = rig.run_until("done")
    assert out.outcome == "kept" and out.gripper_cmd_closed is True


def _release(rig: Rig) -> None:
    rig.to_engaged()
    rig.run_until("releasing", max_s=0.5, held_mass_kg=0.2)


def test_person_takes_the_object_released_and_retreat(make_rig: type[Rig]) -> None:
    rig = make_rig()
    _release(rig)
    rig.object_in_gripper = False
    rig.active = Gesture.NO_CONTACT
    out = rig.run_until("retreat", max_s=1.0)
    assert out.load_changed == "gripper_only"
    assert out.motions == (MoveTo(HOME_M, "retreat: object handed over"),)
    out = rig.run_until("done")
    assert out.outcome == "released" and out.done and out.gripper_cmd_closed is False


def test_payload_still_held_after_opening_closes_again(make_rig: type[Rig]) -> None:
    rig = make_rig()
    _release(rig)
    rig.active = Gesture.NO_CONTACT
    rig.run_until("verify", max_s=1.0, held_mass_kg=PAYLOAD_KG)
    out = rig.run_until("regrasp", max_s=1.0, held_mass_kg=PAYLOAD_KG)
    assert out.gripper_cmd_closed is True
    out = rig.run_until("present", max_s=1.0)
    assert out.gripper_cmd_closed is True and out.outcome is None


def test_an_undecided_load_closes_again_at_the_verify_deadline(make_rig: type[Rig]) -> None:
    rig = make_rig()
    _release(rig)
    entered = rig.run_until("verify", max_s=1.0, held_mass_kg=0.2).t_s
    out = rig.run_until("regrasp", max_s=2.0, held_mass_kg=0.2)  # 40 %: neither left nor held
    assert out.t_s - entered == pytest.approx(1.0, abs=0.003)


def test_a_grab_during_the_approach_stops_the_arm(make_rig: type[Rig]) -> None:
    rig = make_rig(motion_cycles=500)
    rig.to_present()
    rig.onset(Gesture.TAP)
    rig.offset(Gesture.TAP)
    out = rig.onset(Gesture.GRAB)
    assert out.state == "engaged" and out.motions == (Stop("grabbed while moving closer"),)


def test_events_are_sent_only_to_states_that_take_them(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_present()
    rig.onset(Gesture.TOUCH)
    rig.run(0.3)
    rig.offset(Gesture.TOUCH)
    assert rig.sent() == ["start", "object_held", "arrived"]


def test_outputs_motion_is_the_last_command(make_rig: type[Rig]) -> None:
    rig = make_rig()
    out = rig.run_until("transport")
    assert out.motion == MoveTo(HANDOVER_M, "transport")
    assert rig.step().motion is None


def test_still_grabbing_after_a_regrasp_engages_again(make_rig: type[Rig]) -> None:
    rig = make_rig()
    _release(rig)
    rig.run_until("verify", max_s=1.0, held_mass_kg=PAYLOAD_KG)
    rig.run_until("regrasp", max_s=1.0, held_mass_kg=PAYLOAD_KG)
    assert rig.active is Gesture.GRAB  # no new onset: the detector still says grab
    out = rig.run_until("engaged", max_s=1.0)
    assert out.gripper_cmd_closed is True
    assert "present" in [o.state for o in rig.outputs[-3:]]


def test_a_person_who_lets_go_while_it_opens_is_verified_at_once(make_rig: type[Rig]) -> None:
    rig = make_rig()
    _release(rig)
    out = rig.offset(Gesture.GRAB)
    assert out.state == "verify" and out.gripper_cmd_closed is False


def test_the_load_is_judged_only_once_the_gripper_is_fully_open(make_rig: type[Rig]) -> None:
    # A grab that ends while the fingers are still opening reaches verify early; the load is
    # still on the fingers then, which must not read as "the person did not take it".
    rig = make_rig()
    _release(rig)
    rig.active = Gesture.NO_CONTACT
    out = rig.step([GestureEvent(rig.t_s, "offset", Gesture.GRAB)], gripper_is_open=False)
    assert out.state == "verify"
    outs = rig.run(0.3, gripper_is_open=False, held_mass_kg=PAYLOAD_KG)
    assert {o.state for o in outs} == {"verify"}
    rig.object_in_gripper = False
    out = rig.run_until("retreat", max_s=1.0, held_mass_kg=0.0)
    assert out.load_changed == "gripper_only"


def test_a_sensor_step_during_a_grab_is_no_pull_but_a_hands_pull_on_top_is(
    make_rig: type[Rig],
) -> None:
    rig = make_rig()
    rig.to_engaged()
    rig.force_contact_base_n = np.array(
        [5.0, 0.0, 0.0]
    )  # a 5 N bias jump along the pull, in one cycle
    outs = rig.run(1.0)
    assert {o.state for o in outs} == {"engaged"}
    assert all(o.gripper_cmd_closed for o in outs)
    assert outs[-1].gate is not None and outs[-1].gate.pull_n == pytest.approx(0.0)
    rig.ramp_force([8.5, 0.0, 0.0])  # the person pulls 3.5 N, built over 50 ms
    out = rig.run_until("releasing", max_s=0.5)
    assert out.gate is not None and out.gate.pull_n == pytest.approx(3.5)


def test_without_the_step_guard_a_sensor_step_reads_as_a_pull(make_rig: type[Rig]) -> None:
    gate = replace(ControllerConfig().gate, sensor_step_k=0.0)
    rig = make_rig(replace(ControllerConfig(), gate=gate))
    rig.to_engaged()
    rig.force_contact_base_n = np.array([5.0, 0.0, 0.0])
    assert rig.run_until("releasing", max_s=0.5).gate.pull_n == pytest.approx(5.0)
