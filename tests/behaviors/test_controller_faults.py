"""Faults end the episode holding the object: the arm stops, the gripper never opens."""

from __future__ import annotations

import numpy as np
import pytest
from behaviors_rig import Rig

from behaviors.commands import Stop

NAN = float("nan")


def _assert_faulted(out, kind: str) -> None:
    assert out.state == "fault" and out.done and out.outcome == "fault"
    assert out.fault_reason is not None and out.fault_reason.startswith(kind)
    assert out.gripper_cmd_closed is True
    assert isinstance(out.motion, Stop)


@pytest.mark.parametrize(
    ("override", "kind"),
    [
        ({"wrench_raw_sensor": np.array([0, 0, NAN, 0, 0, 0])}, "non_finite"),
        ({"force_contact_base_n": np.array([np.inf, 0, 0])}, "non_finite"),
        ({"held_mass_kg": NAN}, "non_finite"),
        ({"wrench_raw_sensor": np.array([0, 0, -48.0, 0, 0, 0])}, "saturated"),
        ({"wrench_raw_sensor": np.array([0, 0, -10, 0, 9.6, 0])}, "saturated"),
        ({"force_contact_base_n": np.array([30.0, 30.0, 0])}, "force_limit"),
    ],
)
@pytest.mark.parametrize("where", ["transport", "present", "engaged", "releasing"])
def test_each_rule_faults_in_every_phase(
    make_rig: type[Rig], override: dict, kind: str, where: str
) -> None:
    rig = make_rig(motion_cycles=1000)
    if where == "engaged":
        rig.to_engaged()
    elif where == "releasing":
        rig.to_engaged()
        rig.run_until("releasing", max_s=0.5, held_mass_kg=0.2)
    else:
        rig.run_until(where)
    out = rig.step(**override)
    _assert_faulted(out, kind)
    later = rig.run(0.5)
    assert all(o.state == "fault" and o.gripper_cmd_closed and o.motions == () for o in later)


def test_a_fault_during_opening_closes_the_gripper_again(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_engaged()
    assert rig.run_until("releasing", max_s=0.5, held_mass_kg=0.2).gripper_cmd_closed is False
    out = rig.step(held_mass_kg=NAN)
    assert out.gripper_cmd_closed is True


def test_a_fault_after_the_handover_leaves_the_empty_gripper_open(make_rig: type[Rig]) -> None:
    rig = make_rig(motion_cycles=1000)
    rig.to_engaged()
    rig.run_until("releasing", max_s=0.5, held_mass_kg=0.2)
    rig.object_in_gripper = False
    rig.run_until("retreat", max_s=1.0)
    out = rig.step(held_mass_kg=NAN)
    assert out.state == "fault" and out.gripper_cmd_closed is False  # not re-closed on nothing


def test_a_reading_frozen_for_more_than_ten_cycles_faults(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_present()
    frozen = np.array([0.1, 0.2, -10.0, 0.0, 0.01, 0.0])
    outs = [rig.step(wrench_raw_sensor=frozen) for _ in range(11)]  # 10 repeats
    assert all(o.state == "present" for o in outs)
    _assert_faulted(rig.step(wrench_raw_sensor=frozen), "frozen")


@pytest.mark.parametrize(
    "override",
    [
        {"wrench_raw_sensor": np.zeros(5)},
        {"force_contact_base_n": "heavy"},
        {"t_s": NAN},
        {"flange_position_base_m": None},
    ],
)
def test_malformed_inputs_are_faults_not_crashes(make_rig: type[Rig], override: dict) -> None:
    rig = make_rig()
    rig.to_engaged()
    out = rig.step(**override)
    _assert_faulted(out, "exception")


def test_a_fault_on_the_first_cycle_closes_on_nothing_and_stops(make_rig: type[Rig]) -> None:
    rig = make_rig()
    out = rig.step(held_mass_kg=NAN)
    _assert_faulted(out, "non_finite")
    assert out.events_sent == ("fault_detected",)


def test_if_the_chart_itself_fails_the_fault_is_latched(
    make_rig: type[Rig], monkeypatch: pytest.MonkeyPatch
) -> None:
    rig = make_rig()
    rig.to_engaged()
    rig.run_until("releasing", max_s=0.5, held_mass_kg=0.2)

    def broken(event: str, t_s: float, **kwargs: object) -> None:
        raise RuntimeError("chart unavailable")

    monkeypatch.setattr(rig.ctl.chart, "send_at", broken)
    out = rig.step(wrench_raw_sensor=np.full(6, NAN))
    _assert_faulted(out, "non_finite")
    assert "chart unavailable" in (out.fault_reason or "")
    later = rig.run(0.1)
    assert all(o.state == "fault" and o.gripper_cmd_closed and o.motions == () for o in later)


def test_a_fault_reported_by_the_loop_stops_and_holds(make_rig: type[Rig]) -> None:
    rig = make_rig()
    rig.to_engaged()
    rig.run_until("releasing", max_s=0.5, held_mass_kg=0.2)
    rig.ctl.fault(rig.t_s, "motion: Ruckig refused")
    out = rig.step()
    _assert_faulted(out, "motion: Ruckig refused")
    rig.ctl.fault(rig.t_s, "a second report")  # ignored: the first fault stands
    assert rig.step().fault_reason == "motion: Ruckig refused"
