"""The README's "Testing behaviour changes" examples are real: its unit tests run as written,
its scenario is the shipped file, its parametrize helper collects the shipped scenarios."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent
SECTION = "## Testing behaviour changes"


def _section() -> str:
    text = (ROOT / "README.md").read_text()
    start = text.index(SECTION)
    end = text.find("\n## ", start + len(SECTION))
    return text[start : end if end >= 0 else len(text)]


def _blocks(language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```$", _section(), re.MULTILINE | re.DOTALL)


def _run_block(code: str) -> dict[str, Any]:
    namespace: dict[str, Any] = {"__name__": "readme_example"}
    exec(compile(code, "README.md", "exec"), namespace)
    return namespace


@pytest.fixture
def at_the_root(monkeypatch: pytest.MonkeyPatch) -> None:
    """The examples name files relative to the repository, as a user in it runs them."""
    monkeypatch.chdir(ROOT)


@pytest.mark.usefixtures("at_the_root")
def test_the_kits_unit_test_examples_pass_as_written() -> None:
    blocks = [b for b in _blocks("python") if "behaviors.testing" in b]
    assert len(blocks) == 2
    ran = []
    for code in blocks:
        for name, test in _run_block(code).items():
            if name.startswith("test_"):
                test()
                ran.append(name)
    assert ran == [
        "test_a_grab_that_carries_half_the_weight_opens_the_gripper",
        "test_a_grab_while_moving_closer_stops_the_arm",
    ]
    rig_test = next(b for b in blocks if "ControllerRig" in b)
    body = rig_test.split("-> None:\n", 1)[1]
    assert len(body.strip().splitlines()) <= 10  # the "ten-line" unit test


def test_the_kits_rig_example_fails_when_the_gate_is_stricter(
    at_the_root: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The example tests the configuration it names: with a share above one half it fails.
    text = (ROOT / "sim_configs" / "controller.toml").read_text()
    stricter = tmp_path / "sim_configs" / "controller.toml"
    stricter.parent.mkdir()
    stricter.write_text(text.replace("min_load_share = 0.1", "min_load_share = 0.6"))
    code = next(b for b in _blocks("python") if "ControllerRig" in b)
    test = _run_block(code)["test_a_grab_that_carries_half_the_weight_opens_the_gripper"]
    monkeypatch.chdir(tmp_path)
    with pytest.raises(AssertionError, match="never reached releasing"):
        test()


def test_the_scenario_example_is_the_shipped_cooperative_scenario() -> None:
    (toml,) = _blocks("toml")
    assert toml == (ROOT / "sim_configs" / "scenarios" / "cooperative.toml").read_text()


@pytest.mark.usefixtures("at_the_root")
def test_the_parametrize_example_collects_the_shipped_scenarios_by_name() -> None:
    from handover.world.scenario import shipped_scenarios

    code = next(b for b in _blocks("python") if "scenario_params" in b)
    test = _run_block(code)["test_scenario"]
    (mark,) = [m for m in test.pytestmark if m.name == "parametrize"]
    argnames, params = mark.args
    assert argnames == "path"
    assert [p.id for p in params] == shipped_scenarios()
