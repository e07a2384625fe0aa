"""Transport pauses only on a contact the moving arm's residual cannot explain."""

from __future__ import annotations

import numpy as np

from behaviors.bump_rule import BumpRule
from behaviors.commands import Hold
from behaviors.testing import ControllerRig
from perception.gestures import Gesture


def test_an_onset_within_the_motions_residual_does_not_pause_transport(
    make_rig: type[ControllerRig],
) -> None:
    rig = make_rig(motion_cycles=5000)
    rig.run_until("transport")
    rig.force_contact_base_n = np.array([0.5, -0.4, 0.3])  # a moving arm's residual [N]
    out = rig.onset(Gesture.GRAB, motion_explained_n=1.2)
    assert out.state == "transport" and "bump" not in out.events_sent
    outs = rig.run(0.3, motion_explained_n=1.2)
    assert {o.state for o in outs} == {"transport"}
    rig.offset(Gesture.GRAB, motion_explained_n=1.2)
    outs = rig.run(0.5, motion_explained_n=1.2)
    assert {o.state for o in outs} == {"transport"}


def test_a_contact_rising_above_the_motions_residual_pauses_transport(
    make_rig: type[ControllerRig],
) -> None:
    rig = make_rig(motion_cycles=5000)
    rig.run_until("transport")
    rig.force_contact_base_n = np.array([0.5, 0.0, 0.0])
    rig.onset(Gesture.TOUCH, motion_explained_n=1.2)
    assert rig.state == "transport"
    outs = rig.ramp_force([2.0, 0.0, 0.0], duration_s=0.05, motion_explained_n=1.2)
    paused = [o for o in outs if o.state == "transport_paused"]
    assert paused and paused[0].motions == (Hold("bump 1"),)
    # The cycle it paused on is the first with the force above what the motion explains.
    k = outs.index(paused[0])
    assert all(o.state == "transport" for o in outs[:k])


def test_a_bump_pauses_a_moving_arm_at_the_bump_force_whatever_the_motion_explains(
    make_rig: type[ControllerRig],
) -> None:
    rig = make_rig(motion_cycles=5000)
    rig.run_until("transport")
    outs = rig.ramp_force([9.0, 0.0, 0.0], duration_s=0.02, motion_explained_n=20.0)
    assert outs[-1].state == "transport_paused"


def test_on_a_still_arm_every_new_onset_is_a_bump_on_its_own_cycle() -> None:
    rule = BumpRule(8.0)
    assert rule.onset(0.0, 0.0)  # no force yet, nothing explained
    assert not rule.step(0.0, True, 0.0)


def test_an_onset_that_ends_within_the_residual_is_forgotten() -> None:
    rule = BumpRule(8.0)
    assert not rule.onset(0.5, 1.0)
    assert not rule.step(0.6, False, 1.0)  # the contact ended
    assert not rule.step(1.5, False, 1.0)  # a later force without an onset is no bump
    assert rule.step(8.5, False, 1.0)  # ... unless it crosses the bump force
