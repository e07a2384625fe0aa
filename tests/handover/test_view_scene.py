"""What the viewers draw: the arm from the kinematics, the object, the hand, the arrows, and a
log's frames at any time."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from handover.record.cycle import CycleRecord
from handover.record.reader import read_episode
from handover.view.arm_shapes import (
    GRIPPER_STROKE_M,
    LINK_FRAMES,
    OBJECT_POINT_M,
    OBJECT_SIZE_M,
    ArmKinematics,
    arm_shapes,
    finger_gap_m,
)
from handover.view.frame import FrameTracker, ViewFrame
from handover.view.placement import FORCE_SCALE_M_PER_N, Placer
from handover.view.playback import LogPlayback, PlayerClock
from handover.world.person import DEFAULT_POINT_M
from perception.gestures import Gesture, GestureEvent
from robot.model import dh_link_transforms

Q_PRESENT = np.array([2.5, -1.2, 1.8, -2.1, -1.6, -0.6])


def _frame(**changes: object) -> ViewFrame:
    base = {
        "t_s": 1.0,
        "q_rad": tuple(Q_PRESENT.tolist()),
        "gripper_state": "closed",
        "gripper_opening": 0.0,
        "force_contact_base_n": (0.0, 0.0, 0.0),
        "held_mass_kg": 0.5,
    }
    base.update(changes)
    return ViewFrame(**base)  # type: ignore[arg-type]


def _truth(**changes: object) -> dict[str, object]:
    truth: dict[str, object] = {
        "grab_active": False,
        "holding": False,
        "take_start_s": None,
        "actions": [],
        "object_attached": True,
        "object_taken": False,
        "object_dropped": False,
    }
    truth.update(changes)
    return truth


def test_the_links_join_the_joints_of_the_dh_chain_at_any_q() -> None:
    """Each link's cylinder runs from one DH frame origin to the next, checked against the
    plain DH product (not the Pinocchio model the shapes were built with)."""
    kinematics = ArmKinematics()
    shapes = {s.name: s for s in arm_shapes(kinematics) if s.name.startswith("link")}
    rng = np.random.default_rng(4)
    for q in rng.uniform(-np.pi, np.pi, size=(5, 6)):
        frames = {"base": pin.SE3.Identity()}
        frames.update(zip(LINK_FRAMES, kinematics.link_poses(q), strict=True))
        origins = [np.zeros(3)] + [t[:3, 3] for t in dh_link_transforms(q)]
        for i in range(1, 7):
            shape = shapes[f"link{i}"]
            pose = frames[shape.frame]
            axis = pose.rotation @ np.array(shape.rotation)[:, 2]
            centre = pose.act(np.array(shape.position_m))
            half = axis * shape.size_m[2] / 2
            ends = sorted([centre - half, centre + half], key=lambda p: np.linalg.norm(p))
            want = sorted([origins[i - 1], origins[i]], key=lambda p: np.linalg.norm(p))
            for got, expected in zip(ends, want, strict=True):
                np.testing.assert_allclose(got, expected, atol=1e-9)


def test_the_object_is_drawn_where_the_person_touches_it() -> None:
    assert OBJECT_POINT_M == DEFAULT_POINT_M


def test_the_fingers_open_with_the_gripper_and_stop_on_the_object() -> None:
    assert finger_gap_m(1.0, object_in_hand=False) == pytest.approx(GRIPPER_STROKE_M)
    assert finger_gap_m(0.0, object_in_hand=False) == 0.0
    assert finger_gap_m(0.0, object_in_hand=True) == OBJECT_SIZE_M
    assert finger_gap_m(0.3, object_in_hand=False) < finger_gap_m(0.6, object_in_hand=False)
    assert finger_gap_m(float("nan"), object_in_hand=True) == OBJECT_SIZE_M


def test_the_object_follows_the_flange_then_stays_where_it_was_let_go() -> None:
    kinematics = ArmKinematics()
    placer = Placer(kinematics)
    flange = kinematics.flange_pose(Q_PRESENT)
    held = placer.place(_frame(truth=_truth()))
    np.testing.assert_allclose(held.object_position_m, flange.act(np.array(OBJECT_POINT_M)))
    assert held.hand_position_m is None

    q_later = Q_PRESENT + 0.3
    taken = _truth(object_attached=False, object_taken=True, holding=True, actions=["grab"])
    after = placer.place(
        _frame(q_rad=tuple(q_later), truth=taken, object_left_q_rad=tuple(Q_PRESENT))
    )
    np.testing.assert_allclose(after.object_position_m, held.object_position_m)
    assert after.hand_position_m is not None  # the person holds it
    # The hand is on the person's side: away from the robot's base.
    offset = after.hand_position_m - after.object_position_m
    assert float(offset[:2] @ np.array(flange.translation)[:2]) > 0

    dropped = _truth(object_attached=False, object_dropped=True)
    fallen = placer.place(_frame(truth=dropped, object_left_q_rad=tuple(Q_PRESENT)))
    assert fallen.object_position_m[2] == pytest.approx(OBJECT_SIZE_M / 2)
    assert fallen.hand_position_m is None


def test_the_arrows_are_the_contact_force_and_the_gates_pull() -> None:
    placer = Placer(person_direction_xy=(0.0, -1.0))
    gate = {"pull_n": 4.0, "lift_n": 0.0}
    frame = _frame(force_contact_base_n=(0.0, -4.0, 2.0), gate=gate, gate_t_s=1.0)
    placement = placer.place(frame)
    assert placement.contact_force is not None and placement.pull is not None
    np.testing.assert_allclose(
        placement.contact_force.vector_m, np.array([0.0, -4.0, 2.0]) * FORCE_SCALE_M_PER_N
    )
    head = placement.contact_force.tail_m + placement.contact_force.vector_m
    np.testing.assert_allclose(head, placement.object_position_m)  # it acts on the object
    np.testing.assert_allclose(placement.pull.vector_m, [0.0, -4.0 * FORCE_SCALE_M_PER_N, 0.0])
    np.testing.assert_allclose(placement.pull.tail_m, placement.object_position_m)
    # A gate reading from an earlier engaged spell is shown in the panel, not as an arrow.
    stale = placer.place(_frame(gate=gate, gate_t_s=0.5))
    assert stale.pull is None and stale.contact_force is None


def _record(k: int, **changes: object) -> CycleRecord:
    fields: dict[str, object] = {
        "t_s": 0.002 * k,
        "q_rad": Q_PRESENT + 0.001 * k,
        "dq_rad_s": np.zeros(6),
        "q_cmd_rad": np.zeros(6),
        "wrench_raw_sensor": np.zeros(6),
        "wrench_contact_sensor": np.zeros(6),
        "force_contact_base_n": np.array([0.0, 0.0, 1.0]),
        "held_mass_kg": 0.5,
        "gripper": "closed",
        "gripper_opening": 0.0,
        "gripper_cmd_closed": True,
        "compute_us": 100.0,
    }
    fields.update(changes)
    return CycleRecord(**fields)  # type: ignore[arg-type]


def test_the_tracker_keeps_the_latest_of_what_is_written_on_change() -> None:
    tracker = FrameTracker()
    taken = _truth(object_attached=False, object_taken=True)
    records = [
        _record(0, chart_state="engaged", truth=_truth()),
        _record(1, events=(GestureEvent(0.0, "onset", Gesture.GRAB, 0.9),)),
        _record(2, probabilities={"grab": 0.8, "no_contact": 0.2}, gate={"pull_n": 1.0}),
        _record(3, chart_state="releasing", truth=taken),
        _record(4, events=(GestureEvent(0.006, "offset", Gesture.GRAB, 0.9),)),
    ]
    for record in records[:3]:
        tracker.update(record)
    frame = tracker.frame(records[2])
    assert (frame.chart_state, frame.gesture, frame.gate_engaged) == ("engaged", "grab", True)
    assert frame.probabilities == {"grab": 0.8, "no_contact": 0.2}
    assert frame.object_in_hand and frame.object_left_q_rad is None
    for record in records[3:]:
        tracker.update(record)
    later = _record(20)
    tracker.update(later)
    frame = tracker.frame(later)
    assert (frame.chart_state, frame.gesture) == ("releasing", "no_contact")
    assert frame.gate == {"pull_n": 1.0} and not frame.gate_engaged  # kept, no longer read
    assert frame.object_left_q_rad == tuple(records[3].q_rad.tolist())
    assert not frame.object_in_hand


def test_a_logs_frame_at_a_time_is_what_the_log_says_then(short_handover_log: Path) -> None:
    log = read_episode(short_handover_log)
    playback = LogPlayback(log)
    assert playback.setup.scenario == "cooperative"
    assert playback.setup.min_lift_n == log.metadata["setup"]["controller"]["gate"]["min_lift_n"]
    for t, state in log.states:
        frame = playback.frame_at(t + 0.001)
        assert frame.chart_state == state
        i = int(np.searchsorted(log.t_s, t + 0.001, side="right")) - 1
        assert frame.q_rad == tuple(log.q_rad[i].tolist())
    onset = next(e for e in log.events if e.kind == "onset")
    emitted = float(log.event_emit_t_s[log.events.index(onset)])
    assert playback.frame_at(emitted - 0.01).gesture == "no_contact"
    assert playback.frame_at(emitted).gesture == onset.gesture.value
    t_gate = log.gate[-1][0]
    assert playback.frame_at(t_gate).gate_engaged
    assert playback.frame_at(t_gate).gate == log.gate[-1][1]
    assert playback.frame_at(-1.0).t_s == log.t_s[0]
    assert playback.frame_at(1e9).t_s == log.t_s[-1]


def test_the_player_clock_plays_pauses_and_stops_at_the_end() -> None:
    clock = PlayerClock(2.0)
    assert clock.advance(0.5) == 0.0  # paused
    clock.play()
    clock.speed = 2.0
    assert clock.advance(0.5) == pytest.approx(1.0)
    assert clock.advance(5.0) == 2.0 and not clock.playing
    clock.play()  # from the end: starts over
    assert clock.t_s == 0.0 and clock.playing
    clock.seek(7.0)
    assert clock.t_s == 2.0
