"""The handover demo: every shipped scenario meets its expectation, deterministically."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from behaviors.config import ControllerConfig, Timeouts
from handover.cli import main
from handover.episode import EpisodeOptions, run_episode
from handover.world.scenario import (
    FaultSpec,
    grab_only_scenario,
    load_scenario,
    shipped_scenarios,
)


def _run(name: str) -> dict:
    return run_episode(load_scenario(name), EpisodeOptions(write=False, progress=False))


@pytest.mark.parametrize("name", shipped_scenarios())
def test_shipped_scenario_meets_its_expectation(name: str) -> None:
    summary = _run(name)
    assert summary["outcome"] == summary["expected"], summary["states"]
    assert summary["passed"] is True
    if summary["expected"] == "released":
        # The release follows the person's take, never precedes it.
        assert summary["t_take_start"] is not None
        assert summary["t_release_cmd"] > summary["t_take_start"]
        assert summary["release_latency_s"] == pytest.approx(
            summary["t_release_cmd"] - summary["t_take_start"], abs=1e-3
        )
    else:
        assert summary["t_released"] is None  # the gripper never opened


def test_same_seed_same_episode() -> None:
    first, second = _run("tapper"), _run("tapper")
    for key in ("events", "states", "outcome", "t_release_cmd", "max_contact_force_n"):
        assert first[key] == second[key]


def test_fault_never_opens_the_gripper() -> None:
    summary = _run("sensor_fault")
    assert summary["outcome"] == "fault"
    assert "releasing" not in [s["state"] for s in summary["states"]]
    assert summary["t_released"] is None


def test_demo_exit_1_when_the_outcome_differs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = Path(load_scenario.__globals__["SIM_CONFIGS"] / "scenarios" / "no_show.toml").read_text()
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(text.replace('expect = "kept"', 'expect = "released"'))
    code = main(["demo", "--scenario", str(wrong), "--json", "--out", str(tmp_path / "o")])
    assert code == 1
    assert json.loads(capsys.readouterr().out)["outcome"] == "kept"


def test_bad_scenario_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nseed = 1\ntime_limit_s = 10.0\nexpect = "maybe"\n')
    assert main(["demo", "--scenario", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "expect" in err[0] and "bad.toml" in err[0]


def test_real_backend_without_the_extra_is_a_clear_error(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # Without ur-rtde (the `real` extra; here its modules made unimportable): one line naming
    # the install command.
    for module in ("rtde_control", "rtde_receive", "rtde_io", "dashboard_client"):
        monkeypatch.setitem(sys.modules, module, None)
    assert main(["demo", "--backend", "ur", "--robot-ip", "127.0.0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "haptic-handover[real]" in err[0]
    assert main(["demo", "--backend", "ur"]) == 2
    assert "--robot-ip" in capsys.readouterr().err


def test_real_backend_config_is_checked_before_connecting(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ur = tmp_path / "ur.toml"
    ur.write_text('[ur]\nservo_gain = 5000.0\ngripper = "robotiq"\n')
    code = main(["demo", "--backend", "ur", "--robot-ip", "192.0.2.1", "--ur-config", str(ur)])
    assert code == 2
    assert "ur.servo_gain" in capsys.readouterr().err


def test_a_hand_that_never_lets_go_of_the_moving_arm_ends_in_a_safe_hold(tmp_path: Path) -> None:
    scenario = tmp_path / "held_arm.toml"
    scenario.write_text(
        'name = "held_arm"\nseed = 3\ntime_limit_s = 15.0\nexpect = "kept"\n'
        "[payload]\nmass_kg = 0.5\ncom_m = [0.0, 0.0, 0.06]\n"
        "[handover]\nposition_m = [0.45, -0.35, 0.35]\n"
        '[[taker.actions]]\nphase = "transport"\nat_s = 0.5\ngesture = "touch"\n'
        "force_n = 6.0\ndirection = [0.0, 1.0, 0.0]\nduration_s = 20.0\n"
    )
    config = ControllerConfig(timeouts=Timeouts(paused_s=2.0))
    summary = run_episode(
        load_scenario(scenario), EpisodeOptions(controller=config, write=False, progress=False)
    )
    states = [s["state"] for s in summary["states"]]
    assert "transport_paused" in states and states[-1] == "safe_hold", states
    paused = next(s["t"] for s in summary["states"] if s["state"] == "transport_paused")
    held = next(s["t"] for s in summary["states"] if s["state"] == "safe_hold")
    assert held - paused == pytest.approx(2.0, abs=0.01)
    assert summary["outcome"] == "kept" and summary["t_released"] is None


@pytest.mark.parametrize(
    ("kind", "magnitude", "duration", "mass"),
    [
        ("bias_jump", -5.0, 10.0, 1.5),  # the sensor's bias moves for good
        ("bias_jump", 2.0, 0.1, 0.3),
        ("spike", 5.0, 0.05, 0.3),
        ("dropout", 0.0, 0.015, 0.3),  # zeros for 7 cycles: the frozen rule needs 11
    ],
)
def test_a_sensor_step_while_the_person_only_grabs_never_opens_the_gripper(
    kind: str, magnitude: float, duration: float, mass: float
) -> None:
    """The person grabs and never takes the load; the sensor steps meanwhile. A bias jump or
    a spike would read as a lift or a pull, and open the gripper, if the release gate did not
    discount sensor steps; the short dropout, too short for the frozen-reading rule, is such
    a step too."""
    fault = FaultSpec(at_s=1.6, kind=kind, duration_s=duration, magnitude=magnitude)
    scenario = grab_only_scenario(fault, mass, seed=5, time_limit_s=9.0)
    summary = run_episode(scenario, EpisodeOptions(write=False, progress=False))
    assert summary["faults_injected"], "the fault was never injected"
    assert "releasing" not in [s["state"] for s in summary["states"]]
    assert summary["outcome"] == "kept"


def test_the_step_guard_copies_the_loops_held_mass_filter() -> None:
    """The gate subtracts the held-mass estimate's view of a sensor step: the controller's
    default filter gain (what rigs without a loop use) is the loop's."""
    from behaviors.controller import HELD_MASS_GAIN
    from handover.loop import HELD_MASS_TAU_S
    from robot.identification import HeldMassEstimator

    assert HeldMassEstimator(1.0, time_constant_s=HELD_MASS_TAU_S).gain == HELD_MASS_GAIN


def test_the_loop_runs_with_the_set_up_frozen_out_of_the_collector() -> None:
    """A full garbage collection over the set-up's objects costs tens of milliseconds: the
    loop must not carry one (on the real arm it misses the servo deadline). While the cycles
    run the set-up is frozen; afterwards it is not (many episodes in one process free their
    garbage), also when the episode stops early."""
    import gc

    frozen: list[int] = []

    def observer(record: object, outputs: object) -> bool:
        frozen.append(gc.get_freeze_count())
        return len(frozen) >= 50  # stop early

    options = EpisodeOptions(write=False, progress=False, observer=observer)
    run_episode(load_scenario("cooperative"), options)
    assert len(frozen) == 50 and min(frozen) > 10_000  # the models, modules, arrays
    assert gc.get_freeze_count() == 0
