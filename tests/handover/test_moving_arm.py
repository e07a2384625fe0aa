"""The detector on the simulated arm moving through the loop's compensation, realistic errors:
a residual the motion explains is no contact; a person touching the moving arm still is."""

from __future__ import annotations

import numpy as np
import pytest

from handover.episode import EpisodeOptions, run_episode
from handover.moving_arm import AppliedTouch, MovingArmRecording, record_moving_arm
from handover.world.scenario import load_scenario
from handover.world.sim_params import load_sim_params
from perception.detector import GestureDetector
from perception.touch.touch import HoldStyle, TouchParams, touch

HANDOVER_M = (0.45, -0.35, 0.35)
#: A seed whose transport's deceleration leaves a residual the forces alone take for a grab.
RESIDUAL_SEED = 3


def onsets(rec: MovingArmRecording, with_motion: bool) -> list[tuple[float, str]]:
    detector = GestureDetector.default()
    detector.reset(baseline_n=(0.0, 0.0, 0.0))
    found = []
    for i, t in enumerate(rec.t_s.tolist()):
        motion = rec.motion[i] if with_motion else None
        for e in detector.push(t, rec.wrench_contact_sensor[i, :3], motion):
            if e.kind == "onset":
                found.append((t, e.gesture.value))
    return found


@pytest.fixture(scope="module")
def quiet() -> MovingArmRecording:
    assert load_sim_params().sensor.errors == "realistic"
    return record_moving_arm(RESIDUAL_SEED, HANDOVER_M)


def test_a_motion_explained_residual_is_no_onset(quiet: MovingArmRecording) -> None:
    assert quiet.moving_s > 4.0 and np.all(quiet.labels == 0)
    # The premise: without the motion state this residual reads as a contact.
    assert onsets(quiet, with_motion=False)
    assert onsets(quiet, with_motion=True) == []


def test_a_touch_on_the_moving_arm_is_an_onset_within_50_ms() -> None:
    push = TouchParams(
        force_n=5.0,
        duration_s=0.8,
        direction=(1.0, 0.0, 0.0),
        point_m=(0.0, 0.0, 0.16),
        style=HoldStyle(rise_s=0.08, release_s=0.08),
    )
    applied = AppliedTouch(1.2, touch(push, np.random.default_rng(5)), "touch")
    rec = record_moving_arm(RESIDUAL_SEED, HANDOVER_M, touches=(applied,))
    start_s = rec.touches[0][1]
    assert rec.moving[round(start_s / 0.002)]  # touched while the arm moves
    found = onsets(rec, with_motion=True)
    assert found, "no onset for a 5 N touch on the moving arm"
    assert start_s <= found[0][0] <= start_s + 0.05
    assert all(t >= start_s for t, _ in found)  # nothing before it: the motion was explained


def test_the_cooperative_scenario_passes_with_realistic_errors() -> None:
    scenario = load_scenario("cooperative")
    assert load_sim_params(overrides=scenario.sensor).sensor.errors == "realistic"
    summary = run_episode(scenario, EpisodeOptions(write=False, progress=False))
    assert summary["outcome"] == scenario.expect == "released"
