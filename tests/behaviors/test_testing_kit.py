"""The behaviour test kit (behaviors.testing) does what a user's tests rely on: it drives
every transition of the golden table, reaches every state by name, reads a controller.toml
as the CLI does, and its assertions name the first difference."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from behaviors.commands import MoveTo
from behaviors.config import BumpConfig, ControllerConfig
from behaviors.diagram import TABLE_PATH
from behaviors.states import FINAL, OPERATING, ChartState
from behaviors.testing import (
    EVENT_PATHS,
    GUARD_SETUPS,
    HANDOVER_M,
    HOME_M,
    ROUTES,
    ControllerRig,
    Transition,
    chart_in,
    chart_transitions,
    controller_config,
    drive_transition,
    load_controller_toml,
    send,
    table_transitions,
)
from handover.config import SIM_CONFIGS
from handover.episode import load_controller_config
from perception.errors import ParameterError
from perception.gestures import Gesture

GOLDEN = table_transitions(TABLE_PATH.read_text())


def _cases() -> list[tuple[Transition, str]]:
    """Each golden row with the state it is driven from (every operating state for the
    transitions of ``operating``)."""
    cases = []
    for row in GOLDEN:
        sources = sorted(OPERATING) if row.source == "operating" else [row.source]
        cases += [(row, str(source)) for source in sources]
    return cases


def test_the_golden_table_is_the_charts_transitions() -> None:
    assert GOLDEN == chart_transitions()
    assert len(GOLDEN) == TABLE_PATH.read_text().count("\n") - 2  # header and rule


@pytest.mark.parametrize(("row", "source"), _cases(), ids=lambda c: str(c))
def test_the_kit_drives_every_transition_of_the_golden_table(row: Transition, source: str) -> None:
    chart = drive_transition(row, from_state=source if row.source == "operating" else None)
    assert chart.state_id == row.target
    assert chart.is_terminated is (ChartState(row.target) in FINAL)


def test_every_guard_of_the_chart_has_a_setup_and_both_sides_are_driven() -> None:
    guards = {row.guard for row in GOLDEN if row.guard is not None}
    assert guards == set(GUARD_SETUPS)
    # The unguarded alternative of a guarded bump is taken when the guard fails.
    bump = Transition("transport", "bump", None, "transport_paused")
    assert drive_transition(bump).state_id == "transport_paused"
    assert drive_transition(bump, config=ControllerConfig(bump=BumpConfig(max_bumps=1))).bumps == 1


def test_a_transition_the_chart_lacks_or_an_unnamed_start_is_refused() -> None:
    with pytest.raises(KeyError, match="no transition"):
        drive_transition(Transition("present", "release", None, "releasing"))
    with pytest.raises(ValueError, match="from_state"):
        drive_transition(Transition("operating", "fault_detected", None, "fault"))
    with pytest.raises(KeyError, match="'Nowhere'"):
        table_transitions("| Present | Grab | | Nowhere |\n")


def test_every_operating_state_has_an_event_path() -> None:
    assert set(EVENT_PATHS) == OPERATING
    for state in EVENT_PATHS:
        assert chart_in(state).state_id == state


def test_send_returns_the_commands_of_its_event_only() -> None:
    chart = chart_in("acquire")
    assert send(chart, "object_held") == ((MoveTo(HANDOVER_M, "transport"),), "with_object")
    assert send(chart, "arrived") == ((), None)


@pytest.mark.parametrize("state", sorted(ROUTES))
def test_the_rig_reaches_every_state_by_name(state: ChartState) -> None:
    rig = ControllerRig()
    out = rig.reach(state)
    assert out.state == state and rig.state == state
    assert rig.states()[-1] == state and rig.states()[0] == "idle"
    assert out.done is (state in FINAL)


def test_the_rig_records_states_commands_and_verdicts() -> None:
    rig = ControllerRig(motion_cycles=10)
    rig.reach("done")
    assert rig.states() == [
        "idle",
        "acquire",
        "transport",
        "present",
        "engaged",
        "releasing",
        "verify",
        "retreat",
        "done",
    ]
    assert rig.motions() == [
        MoveTo(HANDOVER_M, "transport"),
        MoveTo(HOME_M, "retreat: object handed over"),
    ]
    # Closed from the first cycle (acquire), open on the release, never closed again.
    releasing = next(o.t_s for o in rig.outputs if o.state == "releasing")
    assert rig.gripper_changes() == [(0.0, True), (releasing, False)]
    verdicts = rig.verdicts()
    assert verdicts and all(v.grab_held for v in verdicts)
    assert verdicts[-1].release and not any(v.release for v in verdicts[:-1])
    assert rig.sent()[:3] == ["start", "object_held", "arrived"]
    assert rig.last.outcome == "released"


def test_assert_path_names_the_first_difference() -> None:
    rig = ControllerRig()
    rig.reach("fault")
    rig.assert_path(expect=["present", "fault"], forbid=["engaged"])
    with pytest.raises(AssertionError, match=r"expect_states\[1\]: 'engaged' was not entered"):
        rig.assert_path(expect=["present", "engaged", "fault"])
    with pytest.raises(AssertionError, match="forbid_states: entered 'transport' at 0.404 s"):
        rig.assert_path(forbid=["transport"])


def test_reach_needs_a_fresh_rig_and_a_route() -> None:
    rig = ControllerRig()
    with pytest.raises(KeyError):
        rig.reach("idle")  # a fresh rig is in idle
    rig.step()
    with pytest.raises(RuntimeError, match="fresh"):
        rig.reach("present")


def test_a_route_that_no_longer_leads_there_says_where_it_ended() -> None:
    never_settles = dataclasses.replace(
        ControllerConfig().acquire, min_mass_kg=1.0
    )  # the 0.5 kg payload is no grasp
    rig = ControllerRig(dataclasses.replace(ControllerConfig(), acquire=never_settles))
    with pytest.raises(AssertionError, match="never reached transport; stuck in"):
        rig.reach("present")


def test_the_shipped_controller_toml_reads_as_the_cli_reads_it() -> None:
    path = SIM_CONFIGS / "controller.toml"
    assert load_controller_toml(path) == load_controller_config(path) == ControllerConfig()
    assert controller_config(str(path)) == controller_config(None)
    cfg = ControllerConfig(bump=BumpConfig(max_bumps=1))
    assert controller_config(cfg) is cfg
    assert ControllerRig(path).config == ControllerConfig()


def test_a_changed_threshold_in_a_toml_reaches_the_controller(tmp_path: Path) -> None:
    toml = tmp_path / "controller.toml"
    toml.write_text(
        "person_direction_xy = [0.0, -1.0]\n[gate]\nmin_pull_n = 4.5\n"
        "max_carry_per_weight = inf\n[timeouts]\npresent_s = 2.0\n"
    )
    cfg = load_controller_toml(toml)
    assert cfg.gate.min_pull_n == 4.5 and cfg.gate.max_carry_per_weight == float("inf")
    assert cfg.person_direction_xy == (0.0, -1.0)
    assert cfg.gate.dwell_s == ControllerConfig().gate.dwell_s  # the rest: the defaults
    assert cfg == load_controller_config(toml)
    rig = ControllerRig(toml)
    entered = rig.reach("present").t_s
    assert rig.run_until("retreat", max_s=3.0).t_s - entered == pytest.approx(2.0, abs=0.003)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[gate]\nmin_pull = 3.0\n", "gate.min_pull"),
        ("[gates]\nmin_pull_n = 3.0\n", "gates"),
        ("[gate]\ndwell_s = -1.0\n", "gate.dwell_s"),
        ("gate = 3\n", "gate"),
        ("[bump]\nforce_n = 45.0\n", "bump.force_n"),
    ],
)
def test_a_bad_toml_names_the_file_and_the_field(tmp_path: Path, text: str, message: str) -> None:
    toml = tmp_path / "bad.toml"
    toml.write_text(text)
    with pytest.raises(ParameterError) as error:
        load_controller_toml(toml)
    assert str(toml) in str(error.value) and message in str(error.value)


def test_a_file_that_is_no_toml_or_missing_is_named(tmp_path: Path) -> None:
    bad = tmp_path / "broken.toml"
    bad.write_text("[gate\n")
    with pytest.raises(ValueError, match="broken.toml: not valid TOML"):
        load_controller_toml(bad)
    with pytest.raises(FileNotFoundError):
        load_controller_toml(tmp_path / "missing.toml")


def test_a_gesture_event_takes_readings_for_its_cycle() -> None:
    rig = ControllerRig()
    rig.reach("present")
    out = rig.onset(Gesture.GRAB, held_mass_kg=float("nan"))  # a NaN on the grab's cycle
    assert out.state == "fault" and out.gripper_cmd_closed is True
    assert "grab" not in out.events_sent
