"""The lift since the grab's onset: a firm grip's own wobble is not a take, a take still is.

A firm squeeze's contact forces wander in direction, so when the detector names the grab the
net force may already lift a light object by most of its weight (person 112 of the tuner's
seed 7: 0.106 kg, 12 N per side, share 0.69 read at the grab's onset, dropped). The gate
counts only the lift gained after the onset (up to ``onset_lift_cap_n`` of it discounted).
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from behaviors.config import ControllerConfig, GateThresholds
from behaviors.gate_trackers import OnsetLift
from behaviors.release_gate import GRAVITY_M_S2, carried_force_n
from behaviors.testing import ControllerRig as Rig
from perception.gestures import Gesture, GestureEvent

LIGHT_KG = 0.106  # the object of the dropped episode
CAP_N = GateThresholds().onset_lift_cap_n
#: A gate that a share of 0.25 and a lift of 1 N open, so that the light object's onset
#: reading alone would open it without the discount (the shipped gate needs 2 N of lift, more
#: than this object weighs): these tests are about the onset's discount, from the first
#: reading (the window's tests give their own). The carry limit
#: (``max_carry_per_weight``, which credits at most 1.2 x this object's 1.04 N) is off: the
#: readings here lift it by up to 1.8 N, and the discount is what they test.
LIGHT_GATE = replace(
    GateThresholds(),
    min_load_share=0.25,
    min_pull_n=3.0,
    min_lift_n=1.0,
    onset_window_s=0.0,
    max_carry_per_weight=math.inf,
)


def light_rig(make_rig, **gate: float):
    """A rig with :data:`LIGHT_GATE` (``gate`` overrides its fields)."""
    return make_rig(replace(ControllerConfig(), gate=replace(LIGHT_GATE, **gate)))


def held_for(carried_n: float) -> float:
    """The held-mass estimate [kg] while the person applies ``carried_n`` upward."""
    return LIGHT_KG - carried_n / GRAVITY_M_S2


def light(carried_n: float) -> dict[str, float]:
    """Readings of the light object with ``carried_n`` [N] lifted off the gripper."""
    return {"expected_mass_kg": LIGHT_KG, "held_mass_kg": held_for(carried_n)}


def grab_with(rig: Rig, carried_n: float, revision: bool = False) -> None:
    """The detector names a grab while the object reads ``carried_n`` lifted."""
    rig.active = Gesture.GRAB
    rig.step([GestureEvent(rig.t_s, "onset", Gesture.GRAB, revision=revision)], **light(carried_n))


def test_carried_force_is_the_weight_the_gripper_no_longer_holds() -> None:
    assert carried_force_n(0.06, 0.1) == pytest.approx(0.04 * GRAVITY_M_S2)
    # Not clipped: pushed up beyond its weight, or pressed down.
    assert carried_force_n(-0.02, 0.1) == pytest.approx(0.12 * GRAVITY_M_S2)
    assert carried_force_n(0.13, 0.1) == pytest.approx(-0.03 * GRAVITY_M_S2)


@pytest.mark.parametrize(
    ("held", "expected"), [(0.1, None), (0.1, 0.0), (math.nan, 0.5), (0.1, math.inf)]
)
def test_unknown_carried_force_is_zero(held: float, expected: float | None) -> None:
    assert carried_force_n(held, expected) == 0.0


def test_the_onset_is_the_first_reading_clipped_to_the_cap() -> None:
    onset = OnsetLift()
    assert onset.onset_n is None
    assert onset.update(0.7, 1.0) == 0.0  # the grip's wobble at the onset: no lift yet
    assert onset.update(1.9, 1.0) == pytest.approx(1.2)
    onset.reset()
    assert onset.update(3.0, 1.0) == pytest.approx(2.0)  # read late: at most the cap hides
    assert onset.update(3.0, 1.0) == pytest.approx(2.0)
    onset.reset()
    assert onset.update(-0.4, 1.0) == pytest.approx(-0.4)  # pressed down: nothing added
    assert onset.onset_n == 0.0
    onset.reset()
    assert math.isnan(onset.update(math.nan, 1.0)) and onset.onset_n == 0.0
    onset.reset()
    assert onset.update(0.7, 0.0) == pytest.approx(0.7)  # cap 0: the whole lift counts


def test_within_the_window_the_highest_reading_is_the_onset() -> None:
    onset = OnsetLift()
    assert onset.update(0.1, 1.0, t_s=5.0, window_s=0.2) == 0.0
    assert onset.update(0.6, 1.0, t_s=5.1, window_s=0.2) == 0.0  # the squeeze builds: onset
    assert onset.update(0.3, 1.0, t_s=5.15, window_s=0.2) == pytest.approx(-0.3)
    assert onset.update(1.4, 1.0, t_s=5.19, window_s=0.2) == pytest.approx(0.4)  # the cap
    assert onset.onset_n == 1.0
    assert onset.update(2.5, 1.0, t_s=5.2, window_s=0.2) == pytest.approx(1.5)  # window over
    assert onset.onset_n == 1.0
    onset.reset()
    assert onset.update(0.2, 1.0, t_s=6.0, window_s=0.2) == 0.0  # a new contact, a new window
    assert onset.update(0.9, 1.0, t_s=6.3, window_s=0.2) == pytest.approx(0.7)


def test_a_firm_grip_that_wobbles_up_as_it_builds_does_not_release(make_rig) -> None:
    # Person 1835 of the tuner's seed 7: 0.145 kg, 14.6 N per side; the grab is named while
    # the squeeze builds and its wobble lifts the object by 2.4 N within 0.2 s, no take yet.
    # The shipped gate (2 N of lift) released it from the first reading's onset. (The carry
    # limit stops this grip too, test_controller_cycle.py; off here: this is the onset's.)
    gate = GateThresholds(max_carry_per_weight=math.inf)
    config = replace(ControllerConfig(), gate=gate)
    rig = make_rig(config)
    rig.to_present()
    grab_with(rig, 0.0)
    for k in range(100):  # 0.2 s: the wobble rises to 2.4 N with the squeeze
        out = rig.step(**light(min(2.4, 2.4 * k / 75)))
        assert out.state == "engaged"
    outs = rig.run(1.0, **light(2.4))  # and stays
    assert {o.state for o in outs} == {"engaged"}
    assert outs[-1].gate is not None
    assert outs[-1].gate.lift_n == pytest.approx(2.4 - gate.onset_lift_cap_n)
    # The same grip with the first reading as the onset opens the gripper.
    rig = make_rig(replace(config, gate=replace(gate, onset_window_s=0.0)))
    rig.to_present()
    grab_with(rig, 0.0)
    outs = [rig.step(**light(min(2.4, 2.4 * k / 75))) for k in range(100)]
    released = next(o for o in outs if o.state == "releasing")
    assert released.gate is not None and released.gate.load_share_reached


def test_a_grip_whose_wobble_reads_as_the_whole_weight_does_not_release(make_rig) -> None:
    rig = light_rig(make_rig)
    rig.to_present()
    grab_with(rig, 0.75)  # share 0.72 at the onset, before any take
    outs = rig.run(1.0, **light(1.09))  # the wobble turns further up: share 1, 1.09 N
    assert {o.state for o in outs} == {"engaged"}
    assert all(o.gripper_cmd_closed for o in outs)
    last = outs[-1].gate
    assert last is not None and last.load_share == 1.0
    assert last.lift_n == pytest.approx(1.09 - 0.75)


def test_the_same_readings_released_when_the_whole_lift_counted(make_rig) -> None:
    rig = light_rig(make_rig, onset_lift_cap_n=0.0)
    rig.to_present()
    grab_with(rig, 0.75)
    out = rig.run_until("releasing", max_s=1.0, **light(1.09))
    assert out.gate is not None and out.gate.load_share_reached


def test_a_real_take_after_the_onset_still_releases(make_rig) -> None:
    rig = light_rig(make_rig)
    rig.to_present()
    grab_with(rig, 0.75)
    rig.run(0.3, **light(0.75))
    start = rig.t_s
    out = rig.run_until("releasing", max_s=0.5, **light(0.75 + 1.04))  # takes its weight
    assert out.t_s - start == pytest.approx(LIGHT_GATE.dwell_s, abs=1e-9)
    assert out.gate is not None and out.gate.lift_n == pytest.approx(1.04)


def test_a_pull_still_releases_whatever_the_onset(make_rig) -> None:
    rig = light_rig(make_rig)
    rig.to_present()
    grab_with(rig, 0.75)
    rig.ramp_force(rig.force_contact_base_n + [3.5, 0.0, 0.0], **light(0.75))  # away from the base
    out = rig.run_until("releasing", max_s=0.5, **light(0.75))
    assert out.gate is not None and out.gate.pull_reached


def test_a_grab_revised_into_a_slip_and_back_keeps_its_onset(make_rig) -> None:
    rig = light_rig(make_rig)
    rig.to_present()
    grab_with(rig, 0.2)
    rig.run(0.1, **light(0.2))
    rig.revise(Gesture.GRAB, Gesture.SLIP)
    rig.run(0.3, **light(1.3))  # the take begins while the detector calls it a slip
    assert rig.state == "slipping"
    rig.active = Gesture.GRAB
    rig.step([GestureEvent(rig.t_s, "onset", Gesture.GRAB, revision=True)], **light(1.3))
    out = rig.run_until("releasing", max_s=0.5, **light(1.3))
    assert out.gate is not None and out.gate.lift_n == pytest.approx(1.1)  # from 0.2 N, not 1 N


def test_a_new_contact_after_letting_go_takes_a_new_onset(make_rig) -> None:
    rig = light_rig(make_rig)
    rig.to_present()
    grab_with(rig, 0.2)
    rig.offset(Gesture.GRAB)  # let go: no contact
    rig.run_until("present", max_s=0.5, **light(0.0))
    grab_with(rig, 0.9)  # another grip, wobbling up from the start
    outs = rig.run(1.0, **light(1.2))
    assert {o.state for o in outs} == {"engaged"}
    assert outs[-1].gate is not None and outs[-1].gate.lift_n == pytest.approx(0.3)


def test_the_cap_bounds_what_a_grab_read_late_hides(make_rig) -> None:
    rig = light_rig(make_rig)
    rig.to_present()
    grab_with(rig, 3.0)  # the take had begun when the grab was named (a heavier object)
    out = rig.step(expected_mass_kg=0.5, held_mass_kg=0.5 - 3.0 / GRAVITY_M_S2)
    assert out.gate is not None and out.gate.lift_n == pytest.approx(3.0 - CAP_N)
