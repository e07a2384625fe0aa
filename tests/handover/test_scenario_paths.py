"""Expected paths in scenarios: ``expect_states`` / ``forbid_states`` are checked by
``handover demo`` (the first difference named, exit 1), and a folder of scenarios runs as one
pytest test each, named by the scenario (``pytest --scenarios DIR`` or the parametrize
helper)."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from handover.cli import main
from handover.commands.demo import _report
from handover.config import SIM_CONFIGS
from handover.errors import ConfigError
from handover.scenario_tests import (
    ScenarioFailed,
    check_scenario,
    failure_message,
    scenario_files,
    scenario_params,
)
from handover.world.outcome import judge_state_path
from handover.world.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
COOPERATIVE = (SIM_CONFIGS / "scenarios" / "cooperative.toml").read_text()


#: The cooperative scenario without its name and its stated path.
BODY = "".join(
    line + "\n"
    for line in COOPERATIVE.splitlines()
    if not line.startswith(("name =", "expect_states =", "forbid_states ="))
)


def _with_path(name: str, expect: str, forbid: str = "[]") -> str:
    """The cooperative scenario named ``name`` with these expect_states / forbid_states."""
    return f'name = "{name}"\nexpect_states = {expect}\nforbid_states = {forbid}\n' + BODY


@pytest.mark.parametrize(
    ("states", "field"),
    [
        ('expect_states = ["present", "relasing"]', "expect_states[1]"),
        ('forbid_states = ["Fault"]', "forbid_states[0]"),
        ('expect_states = ["present"]\nforbid_states = ["present"]', "forbid_states"),
    ],
)
def test_a_state_path_naming_no_state_fails_at_load(
    tmp_path: Path, states: str, field: str
) -> None:
    path = tmp_path / "s.toml"
    path.write_text(f'name = "s"\n{states}\n{BODY}')
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert info.value.field == field and str(path) in str(info.value)


def test_the_states_are_judged_against_the_summarys_states() -> None:
    states = [{"t": 0.2, "state": "acquire"}, {"t": 0.8, "state": "fault"}]
    assert judge_state_path((), (), states) is None
    assert judge_state_path(("idle", "acquire", "fault"), ("transport",), states) is None
    assert judge_state_path((), ("fault",), states) == (
        "forbid_states: entered 'fault' at 0.800 s (path: idle -> acquire -> fault)"
    )


def test_demo_names_the_first_differing_state_and_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = tmp_path / "lapsed.toml"
    scenario.write_text(_with_path("lapsed", '["present", "engaged", "grab_lapsed", "releasing"]'))
    code = main(["demo", "--scenario", str(scenario), "--json", "--out", str(tmp_path / "o")])
    summary = json.loads(capsys.readouterr().out)
    assert code == 1
    assert summary["outcome"] == "released" and summary["passed"] is False  # the outcome held
    difference = summary["path_difference"]
    assert difference.startswith("expect_states[2]: 'grab_lapsed' was not entered after 'engaged'")
    assert "engaged -> releasing -> verify" in difference
    assert failure_message(summary) == f"lapsed: {difference}"
    # Without --json the verdict line says it.
    assert _report(argparse.Namespace(json=False), summary) == 1
    verdict = capsys.readouterr().err.strip()
    assert verdict.startswith("FAIL: lapsed: outcome released (expected released)")
    assert f"; states: {difference}; summary in " in verdict


def test_a_forbidden_state_entered_fails_the_scenario(tmp_path: Path) -> None:
    forbidden = tmp_path / "no_verify.toml"
    text = _with_path("no_verify", '["present"]', '["verify"]')
    forbidden.write_text(text.replace("time_limit_s = 30.0", "time_limit_s = 6.0"))
    with pytest.raises(ScenarioFailed, match=r"no_verify: forbid_states: entered 'verify' at"):
        check_scenario(forbidden)


def test_the_parametrize_helper_names_each_scenario(tmp_path: Path) -> None:
    shipped = scenario_params(SIM_CONFIGS / "scenarios")
    assert [p.id for p in shipped] == [p.stem for p in scenario_files(SIM_CONFIGS / "scenarios")]
    (tmp_path / "a_file.toml").write_text(_with_path("named_inside", '["present"]'))
    (tmp_path / "broken.toml").write_text("name = \n")
    (tmp_path / "notes.txt").write_text("not a scenario")
    params = scenario_params(tmp_path)
    assert [(p.id, p.values[0].name) for p in params] == [
        ("named_inside", "a_file.toml"),
        ("broken", "broken.toml"),  # unreadable: named by its file, fails when run
    ]
    with pytest.raises(ConfigError, match="no such folder"):
        scenario_files(tmp_path / "missing")


def test_pytest_scenarios_runs_a_folder_one_test_per_scenario(tmp_path: Path) -> None:
    folder = tmp_path / "my_scenarios"
    folder.mkdir()
    (folder / "good.toml").write_text(
        _with_path("takes_it", '["present", "engaged", "releasing"]', '["transport_paused"]')
    )
    # Grabbed 2.5 s into present: in time for the shipped 20 s present timeout, too late for
    # the 2 s of the configuration given with --scenarios-config.
    late = _with_path("grabs_late", '["present", "engaged", "releasing"]')
    (folder / "late.toml").write_text(
        late.replace("at_s = 1.0", "at_s = 2.5").replace("at_s = 1.4", "at_s = 2.9")
    )
    config = tmp_path / "impatient.toml"
    config.write_text("[timeouts]\npresent_s = 2.0\n")
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    # As a user runs it outside this repository: the plugin named with -p.
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-p",
            "handover.pytest_scenarios",
            "-p",
            "no:cacheprovider",
            "--scenarios",
            str(folder),
            "--scenarios-config",
            str(config),
            "-rA",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    out = run.stdout
    assert run.returncode == 1, out + run.stderr
    assert "PASSED my_scenarios/good.toml::takes_it" in out
    assert "FAILED my_scenarios/late.toml::grabs_late" in out
    assert (
        "grabs_late: outcome kept (expected released); expect_states[1]: 'engaged' was not "
        "entered after 'present' at "
    ) in out
    assert "from there the path went present -> retreat" in out
    assert "1 failed, 1 passed" in out
