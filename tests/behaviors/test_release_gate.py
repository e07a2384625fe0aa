"""The release gate: grab held AND (load share OR pull) for the dwell time, nothing else."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from behaviors.config import GateThresholds
from behaviors.gate_trackers import DwellTracker, LiftRise, StepGuard
from behaviors.release_gate import (
    GateInputs,
    away_direction_xy,
    carried_limit_n,
    gate_condition,
    gate_step,
    gate_step_releases,
    load_share,
    pull_force_n,
    pushed,
    release_gate,
)

T = GateThresholds(min_load_share=0.3, min_pull_n=3.0, dwell_s=0.06, min_lift_n=1.0)


@pytest.mark.parametrize(
    ("grab", "share", "lift", "pull", "held_s", "release"),
    [
        (True, 0.3, 1.5, 0.0, 0.06, True),  # load share alone
        (True, 0.0, 0.0, 3.0, 0.06, True),  # pull alone
        (True, 0.9, 9.0, 9.0, 0.059, False),  # not long enough
        (False, 1.0, 9.0, 20.0, 5.0, False),  # no grab: never
        (True, 0.29, 2.0, 2.99, 1.0, False),  # neither reached
        (True, 0.8, 0.8, 0.0, 1.0, False),  # a light object's share: too few newtons
        (True, 1.0, 5.0, -2.5, 1.0, False),  # pushed towards the robot by half its lift: a touch
        (True, 1.0, 5.0, -2.49, 1.0, True),  # ... a grip's wander towards it, under half the lift
        (True, 1.0, 1.5, -1.0, 1.0, False),  # a small lift pushed by max_push_n: a touch
        (True, 1.0, 1.5, -0.99, 1.0, True),  # ... a grip's wobble of less than max_push_n
        (True, math.nan, math.nan, math.nan, 1.0, False),  # unknown values never open
    ],
)
def test_release_rule(
    grab: bool, share: float, lift: float, pull: float, held_s: float, release: bool
) -> None:
    verdict = release_gate(GateInputs(grab, share, lift, pull, held_s), T)
    assert verdict.release is release
    assert verdict.condition is gate_condition(grab, share, lift, pull, T)


def test_gate_step_is_the_dwell_and_the_verdict_in_one() -> None:
    """What the controller and the tuner's replay run every cycle: the same verdict as the
    pure gate given the dwell the condition built, and the dwell restarts when it fails."""
    rng = np.random.default_rng(4)
    fast = replace(T, fast_lift_n=0.5, fast_rise_n=0.3, fast_window_s=0.05)
    stepped, reference, bare = DwellTracker(), DwellTracker(), DwellTracker()
    releases = 0
    for k in range(4000):
        t = k * 0.002
        if k % 50 == 0:  # inputs that hold for 100 ms, so that some outlast the dwell
            grab = bool(rng.random() < 0.9)
            share, lift = float(rng.uniform(0.0, 0.6)), float(rng.uniform(0.0, 2.0))
            pull, rise = float(rng.uniform(-1.5, 4.0)), float(rng.choice([math.nan, 0.1, 0.6]))
        verdict = gate_step(stepped, t, grab, share, lift, pull, rise, fast)
        held_s = reference.update(t, gate_condition(grab, share, lift, pull, fast, rise))
        assert verdict == release_gate(GateInputs(grab, share, lift, pull, held_s, rise), fast)
        # The tuner's replay: the release alone, from a dwell of its own.
        assert gate_step_releases(bare, t, grab, share, lift, pull, rise, fast) is verdict.release
        releases += verdict.release
    assert 0 < releases < 4000  # both verdicts were exercised


#: The push may also reach half the lift.
RATIO = GateThresholds(
    min_load_share=0.1, min_pull_n=3.0, dwell_s=0.02, min_lift_n=2.0, max_push_per_lift=0.5
)


@pytest.mark.parametrize(
    ("lift", "push", "ok"),
    [
        (4.0, 1.9, True),  # a take straight up while the grip wanders 1.9 N towards the robot
        (4.0, 2.0, False),  # ... half the lift: no more
        (2.5, 1.2, True),  # under max_push_n: as without the ratio
        (2.5, 2.5, False),  # a touch from below at 45 deg: pushes as much as it lifts
        (2.5, 1.3, False),  # ... or at 62 deg: still more than half its lift
        (1.9, 0.5, False),  # below the lift floor: no push rule opens it
    ],
)
def test_push_may_be_a_share_of_the_lift(lift: float, push: float, ok: bool) -> None:
    assert gate_condition(True, 1.0, lift, -push, RATIO) is ok
    alone = replace(RATIO, max_push_per_lift=0.0)  # max_push_n alone, no share of the lift
    assert gate_condition(True, 1.0, lift, -push, alone) is (push < 1.0 and lift >= 2.0)


def test_unknown_push_counts_as_pushed() -> None:
    assert pushed(4.0, math.nan, RATIO) and pushed(math.nan, math.nan, T)
    assert not pushed(math.nan, 0.0, RATIO)  # the lift floor rejects a NaN lift


@pytest.mark.parametrize("ratio", [-0.1, 1.0, math.nan])
def test_push_ratio_below_one(ratio: float) -> None:
    with pytest.raises(ValueError, match="max_push_per_lift"):
        GateThresholds(max_push_per_lift=ratio)


def test_the_carried_force_is_credited_up_to_a_multiple_of_the_weight() -> None:
    limit = GateThresholds(max_carry_per_weight=1.2)
    assert carried_limit_n(0.145, limit) == pytest.approx(1.2 * 0.145 * 9.81)
    assert carried_limit_n(2.0, replace(limit, max_carry_per_weight=math.inf)) == math.inf
    for unknown in (None, 0.0, math.nan):  # no payload mass: the share shuts the load path
        assert carried_limit_n(unknown, limit) == math.inf


def test_verdict_says_why() -> None:
    verdict = release_gate(GateInputs(True, 0.1, 0.5, 4.0, 0.07, 0.25), T)
    assert verdict.pull_reached and not verdict.load_share_reached
    assert verdict.as_dict() == {
        "release": True,
        "condition": True,
        "grab_held": True,
        "load_share": 0.1,
        "lift_n": 0.5,
        "load_share_reached": False,
        "pull_n": 4.0,
        "pull_reached": True,
        "held_s": 0.07,
        "lift_rise_n": 0.25,
    }


#: 2 N of lift, or 1 N that rose by 0.6 N within 0.1 s (6 N/s).
FAST = GateThresholds(
    min_load_share=0.1,
    min_pull_n=3.0,
    dwell_s=0.02,
    min_lift_n=2.0,
    fast_lift_n=1.0,
    fast_rise_n=0.6,
    fast_window_s=0.1,
)


@pytest.mark.parametrize(
    ("share", "lift", "pull", "rise", "ok"),
    [
        (0.5, 1.2, 0.0, 0.6, True),  # a take's pace: 6 N/s
        (0.5, 1.2, 0.0, 0.59, False),  # a slower rise needs the full floor
        (0.5, 1.99, 0.0, 0.0, False),  # ... which a drift to just under 2 N is not
        (0.5, 0.99, 0.0, 5.0, False),  # fast, but too little lifted
        (0.5, 1.2, 0.0, math.nan, False),  # not read for a window yet
        (0.5, 1.2, -1.0, 0.9, False),  # pushed towards the robot: a touch from below
        (0.09, 1.2, 0.0, 0.9, False),  # the share rule still holds
    ],
)
def test_the_fast_take_counts_a_lower_lift_that_rose_fast(
    share: float, lift: float, pull: float, rise: float, ok: bool
) -> None:
    verdict = release_gate(GateInputs(True, share, lift, pull, 0.02, rise), FAST)
    assert verdict.load_share_reached is ok and verdict.release is ok
    assert gate_condition(True, share, lift, pull, FAST, rise) is ok
    assert not release_gate(GateInputs(False, share, lift, pull, 1.0, rise), FAST).release


def test_a_zero_window_switches_the_fast_take_off() -> None:
    off = GateThresholds(min_lift_n=2.0, fast_window_s=0.0)
    assert not release_gate(GateInputs(True, 0.5, 1.5, 0.0, 1.0, 1.5), off).release
    assert release_gate(GateInputs(True, 0.5, 2.0, 0.0, 1.0, math.nan), off).release


def test_the_rise_is_the_lift_gained_over_the_window() -> None:
    rise = LiftRise()
    lifts = [0.0, 0.1, 0.3, 0.6, 1.0, 1.5, 1.6]
    out = [rise.update(v, 0.01 * k, 0.03) for k, v in enumerate(lifts)]
    assert all(math.isnan(v) for v in out[:3])  # not read for 30 ms yet
    assert out[3:] == pytest.approx([0.6, 0.9, 1.2, 1.0])  # three cycles back
    rise.reset()
    assert math.isnan(rise.update(2.0, 0.07, 0.03))  # a new stay: from scratch
    assert rise.update(2.2, 0.11, 0.03) == pytest.approx(0.2)  # a late cycle: 40 ms back
    assert math.isnan(LiftRise().update(1.0, 0.0, 0.0))  # no window, no rise


def test_a_push_from_below_never_opens_whatever_it_lifts() -> None:
    # A touch at up to 45 deg above the horizontal pushes the object in at least as hard as
    # it lifts it: the load path stays shut at any lift, and the verdict says which path.
    for force_n in (1.5, 3.0, 10.0, 30.0):
        lift, push = force_n * math.sin(math.radians(40)), force_n * math.cos(math.radians(40))
        verdict = release_gate(GateInputs(True, 1.0, lift, -push, 1.0), T)
        assert not verdict.release and not verdict.load_share_reached
    # The pull path is the pull's own: a push never reaches it.
    assert not release_gate(GateInputs(True, 0.0, 0.0, -9.0, 1.0), T).condition


def test_zero_dwell_releases_on_the_first_cycle() -> None:
    assert release_gate(GateInputs(True, 0.5, 2.0, 0.0, 0.0), GateThresholds(dwell_s=0.0)).release


@pytest.mark.parametrize(
    ("held", "expected", "share"),
    [(0.5, 0.5, 0.0), (0.25, 0.5, 0.5), (0.0, 0.5, 1.0), (-0.1, 0.5, 1.0), (0.7, 0.5, 0.0)],
)
def test_load_share_is_the_carried_fraction_clipped(
    held: float, expected: float, share: float
) -> None:
    assert load_share(held, expected) == pytest.approx(share)


@pytest.mark.parametrize(
    ("held", "expected"), [(0.1, None), (0.1, 0.0), (math.nan, 0.5), (0.1, math.inf)]
)
def test_unknown_load_share_is_zero(held: float, expected: float | None) -> None:
    assert load_share(held, expected) == 0.0


def test_pull_is_the_horizontal_force_away_from_the_base() -> None:
    direction = away_direction_xy(np.array([0.0, 0.5, 0.3]), None)
    assert direction is not None and direction.tolist() == [0.0, 1.0]
    assert pull_force_n(np.array([5.0, 2.0, -30.0]), direction) == pytest.approx(2.0)
    assert pull_force_n(np.array([0.0, -4.0, 0.0]), direction) == pytest.approx(-4.0)


def test_a_configured_side_overrides_the_base_direction() -> None:
    direction = away_direction_xy(np.array([0.0, 0.5, 0.3]), (3.0, 4.0))
    assert direction is not None and direction == pytest.approx([0.6, 0.8])
    assert pull_force_n(np.array([3.0, 4.0, 0.0]), direction) == pytest.approx(5.0)


def test_no_direction_above_the_base_means_no_pull() -> None:
    direction = away_direction_xy(np.array([0.0, 0.0, 0.8]), None)
    assert direction is None
    assert pull_force_n(np.array([9.0, 9.0, 0.0]), direction) == 0.0


def test_dwell_tracker_measures_the_unbroken_interval() -> None:
    tracker = DwellTracker()
    assert tracker.update(1.0, True) == 0.0
    assert tracker.update(1.05, True) == pytest.approx(0.05)
    assert tracker.update(1.06, False) == 0.0
    assert tracker.update(1.07, True) == 0.0
    assert tracker.update(1.10, True) == pytest.approx(0.03)
    tracker.reset()
    assert tracker.update(2.0, True) == 0.0


# -- sensor steps ---------------------------------------------------------------------------


def _guard(k: float = 4.0, min_n: float = 0.5, gain: float = 0.1) -> StepGuard:
    guard = StepGuard(k, min_n, gain=gain)
    rng = np.random.default_rng(3)
    for f in rng.normal(0.0, 0.05, (500, 3)):  # a second of a quiet sensor: the RMS settles
        guard.update(*f)
    guard.update(0.0, 0.0, 0.0)  # (a change of 0.1 N or so: no step)
    guard.reset()
    return guard


def test_a_one_cycle_jump_is_a_step_and_a_hands_ramp_of_the_same_size_is_not() -> None:
    guard = _guard()
    assert guard.update(0.0, 0.0, 2.0)  # 2 N up from one cycle to the next
    assert guard.offset_n == (0.0, 0.0, 2.0)
    ramped = _guard()
    for k in range(1, 26):  # the same 2 N built over 50 ms
        assert not ramped.update(0.0, 0.0, 2.0 * k / 25)
    assert ramped.steps == 0 and ramped.offset_n == (0.0, 0.0, 0.0)
    assert ramped.pull_force(np.array([1.0, 2.0, 3.0])) == pytest.approx([1.0, 2.0, 3.0])


def test_a_spikes_rise_and_fall_cancel() -> None:
    guard = _guard()
    for _ in range(26):
        guard.update(5.0, -5.0, 5.0)
    assert guard.pull_force(np.array([5.0, -5.0, 5.0])) == pytest.approx([0.0, 0.0, 0.0])
    guard.update(0.0, 0.0, 0.0)
    assert guard.steps == 2
    assert guard.offset_n == pytest.approx((0.0, 0.0, 0.0))


def test_the_lift_correction_follows_the_held_mass_filter() -> None:
    """The loop's held-mass estimate low-passes the upward force (first order, gain per
    cycle): the correction must show a step exactly as that estimate does."""
    gain = 0.1
    guard = _guard(gain=gain)
    guard.update(0.0, 0.0, 3.0)
    estimate = 0.0
    for _ in range(30):
        estimate += gain * (3.0 - estimate)  # what the estimate shows of the 3 N step
        assert guard.lift_correction_n() == pytest.approx(estimate, rel=1e-12)
        guard.update(0.0, 0.0, 3.0)


def test_the_threshold_follows_the_noise_and_zero_k_switches_the_guard_off() -> None:
    noisy = StepGuard(4.0, 0.5, gain=0.1)
    rng = np.random.default_rng(4)
    for f in rng.normal(0.0, 0.3, (250, 3)):  # the RMS rises to the noise within 0.5 s
        noisy.update(*f)
    noisy.reset()
    for f in rng.normal(0.0, 0.3, (5000, 3)):  # then 10 s of it: its changes are no steps
        noisy.update(*f)
    assert noisy.steps == 0
    off = StepGuard(0.0, 0.5, gain=0.1)
    off.update(0.0, 0.0, 0.0)
    assert not off.update(0.0, 0.0, 10.0)
    assert off.lift_correction_n() == 0.0


def test_a_non_finite_reading_is_no_step_and_starts_afresh() -> None:
    guard = _guard()
    assert not guard.update(math.nan, 0.0, 0.0)
    assert not guard.update(0.0, 0.0, 9.0)  # no change measured across the faulty reading
    assert guard.steps == 0


def test_a_step_while_nobody_touches_stays_discounted_through_the_contact_it_makes() -> None:
    """A bias jump while nobody touches: the detector sees a (phantom) contact a few cycles
    later, and a grab on top of it must not read the jump as lift. A quiet spell without
    contact and without steps starts the sum afresh."""
    guard = _guard()
    guard.update(0.0, 0.0, 3.0, contact=False)  # the jump; the detector has not seen it yet
    for _ in range(10):
        guard.update(0.0, 0.0, 3.0, contact=False)
    for _ in range(500):  # then the detector's contact, a second of it
        guard.update(0.0, 0.0, 3.0, contact=True)
    assert guard.offset_n == (0.0, 0.0, 3.0)
    for _ in range(49):  # contact gone, the force back: no reset before the hold
        guard.update(0.0, 0.0, 0.0, contact=False)
    assert guard.steps == 2 and guard.offset_n == (0.0, 0.0, 0.0)
    guard.update(0.0, 0.0, 5.0, contact=False)
    for _ in range(60):
        guard.update(0.0, 0.0, 5.0, contact=False)  # nobody touches: no phantom after all
    assert guard.steps == 0 and guard.offset_n == (0.0, 0.0, 0.0)
