"""Scenario files: the shipped ones load; every kind of mistake names file, field, reason."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from handover.errors import ConfigError
from handover.world.scenario import load_scenario, shipped_scenarios

BASE = """
name = "t"
seed = 1
time_limit_s = 20.0
expect = "released"
[payload]
mass_kg = 0.5
[handover]
position_m = [0.45, -0.35, 0.35]
"""

GRAB = '[[taker.actions]]\nat_s = 1.0\ngesture = "grab"\nforce_n = 8.0\n'


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def test_the_required_scenarios_ship() -> None:
    required = {
        "cooperative",
        "hesitant",
        "tapper",
        "early_let_go",
        "slip_then_grab",
        "no_show",
        "bump_in_transport",
        "heavy",
        "sensor_fault",
    }
    assert required <= set(shipped_scenarios())
    assert load_scenario("heavy").payload.mass_kg == 2.0


def test_directions_are_normalised_on_load(tmp_path: Path) -> None:
    text = BASE + (
        '[[taker.actions]]\nat_s = 1.0\ngesture = "touch"\nforce_n = 5.0\n'
        "direction = [3.0, 4.0, 0.0]\nduration_s = 1.0\n"
    )
    action = load_scenario(_write(tmp_path, text)).taker.actions[0]
    assert action.direction == pytest.approx((0.6, 0.8, 0.0))
    assert math.isclose(sum(c * c for c in action.direction), 1.0)


@pytest.mark.parametrize(
    ("extra", "field", "reason"),
    [
        ('color = "red"\n', "color", "unknown field"),
        ('[[taker.actions]]\nat_s = 1.0\ngesture = "wave"\n', "taker.actions[0].gesture", "one of"),
        (GRAB.replace("force_n = 8.0", 'force_n = "firm"'), "taker.actions[0].force_n", "number"),
        (
            '[[taker.actions]]\nat_s = 1.0\ngesture = "grab"\n',
            "taker.actions[0].force_n",
            "required",
        ),
        (
            '[[taker.actions]]\nat_s = 1.0\ngesture = "pull"\nforce_n = 5.0\nduration_s = 1.0\n',
            "taker.actions[0].gesture",
            "needs an active grab",
        ),
        (
            GRAB + '[[taker.actions]]\nat_s = 2.0\ngesture = "no_show"\n'
            '[[taker.actions]]\nat_s = 3.0\ngesture = "let_go"\n',
            "taker.actions[2]",
            "after a no_show",
        ),
        (
            '[[taker.actions]]\nat_s = 1.0\ngesture = "let_go"\n',
            "taker.actions[0].gesture",
            "without",
        ),
        (
            '[[taker.actions]]\nat_s = 1.0\ngesture = "touch"\nforce_n = 5.0\n'
            "direction = [0.0, 0.0, 0.0]\nduration_s = 1.0\n",
            "taker.actions[0].direction",
            "non-zero",
        ),
        (
            GRAB
            + '[[taker.actions]]\nat_s = 1.5\ngesture = "take_load"\nshare = 1.5\nrise_s = 0.3\n',
            "taker.actions[1].share",
            "0 < share <= 1",
        ),
        (GRAB.replace("at_s = 1.0", "at_s = -1.0"), "taker.actions[0].at_s", ">= 0"),
        (
            '[[taker.actions]]\nat_s = 1.0\ngesture = "tap"\nforce_n = 5.0\n'
            "direction = [1.0, 0.0, 0.0]\nduration_s = 0.05\nshare = 0.5\n",
            "taker.actions[0].share",
            "not used",
        ),
        (
            '[[taker.actions]]\nphase = "transport"\nat_s = 1.0\ngesture = "grab"\nforce_n = 8.0\n',
            "taker.actions[0].phase",
            "present-phase",
        ),
        ('[[faults]]\nat_s = 1.0\nkind = "melt"\n', "faults[0].kind", "one of"),
        ('[[faults]]\nat_s = 1.0\nkind = "nan"\nduration_s = 0.0\n', "faults[0].duration_s", "0 <"),
        ("[sensor]\nnoise_std_n = -0.1\n", "sensor.noise_std_n", "0-5 N"),
    ],
)
def test_schema_errors_name_the_field(tmp_path: Path, extra: str, field: str, reason: str) -> None:
    # A top-level key must precede the tables in TOML: put `color` before BASE.
    text = extra + BASE if extra.startswith("color") else BASE + extra
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert info.value.field == field
    assert reason in info.value.reason
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ('expect = "released"', 'expect = "maybe"', "expect"),
        ("mass_kg = 0.5", "mass_kg = 9.0", "payload.mass_kg"),
        ("position_m = [0.45, -0.35, 0.35]", "position_m = [2.0, 0.0, 0.3]", "handover.position_m"),
        ("position_m = [0.45, -0.35, 0.35]", "position_m = [0.45, 0.35]", "handover.position_m"),
        # right above the base: no direction away from the robot for the person to stand in
        ("position_m = [0.45, -0.35, 0.35]", "position_m = [0.0, 0.0, 0.5]", "handover.position_m"),
        ("time_limit_s = 20.0", "time_limit_s = 0.1", "time_limit_s"),
        ('name = "t"\n', "", "name"),
    ],
)
def test_top_level_errors(tmp_path: Path, old: str, new: str, field: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_scenario(_write(tmp_path, BASE.replace(old, new)))
    assert info.value.field == field


def test_unknown_scenario_name_lists_the_shipped_ones() -> None:
    with pytest.raises(ConfigError, match="cooperative"):
        load_scenario("no-such-scenario")
