"""Scenario files as tests: run each one's simulated episode and fail with what differed.

:func:`check_scenario` runs one scenario (a shipped name or a file) as ``handover demo``
does, without writing files, and raises :class:`ScenarioFailed` (an ``AssertionError``) when
the outcome is not the scenario's ``expect`` or the states differ from its
``expect_states`` / ``forbid_states`` (the first difference named). :func:`scenario_files`
lists a folder's scenarios and :func:`scenario_params` makes them ``pytest.param``s, one test
per scenario, named by the scenario:

.. code-block:: python

    import pytest
    from handover.scenario_tests import check_scenario, scenario_params

    @pytest.mark.parametrize("path", scenario_params("my_scenarios"))
    def test_scenario(path):
        check_scenario(path)

The pytest plugin :mod:`handover.pytest_scenarios` does the same for ``pytest --scenarios
DIR``.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from behaviors.config import ControllerConfig
from handover.errors import ConfigError


class ScenarioFailed(AssertionError):
    """A scenario's episode did not do what the scenario states; the message says what."""


def scenario_files(folder: str | Path) -> list[Path]:
    """The scenario files (``*.toml``) in ``folder``, sorted by name; a folder that does not
    exist raises :class:`ConfigError`."""
    path = Path(folder)
    if not path.is_dir():
        raise ConfigError(str(path), "(folder)", "no such folder of scenarios")
    return sorted(path.glob("*.toml"))


def scenario_name(path: Path) -> str:
    """The ``name`` a scenario file gives itself, or its file name's stem if it gives none
    (or cannot be read: running it then reports why)."""
    try:
        with path.open("rb") as fh:
            name = tomllib.load(fh).get("name")
    except (OSError, tomllib.TOMLDecodeError):
        return path.stem
    return name if isinstance(name, str) and name else path.stem


def scenario_params(folder: str | Path) -> list[Any]:
    """One ``pytest.param(path, id=name)`` per scenario file of ``folder``, for
    ``@pytest.mark.parametrize("path", scenario_params(folder))``."""
    import pytest

    return [pytest.param(p, id=scenario_name(p)) for p in scenario_files(folder)]


def check_scenario(
    scenario: str | Path, config: ControllerConfig | str | Path | None = None
) -> dict[str, Any]:
    """Run ``scenario`` (a shipped name or a file) with ``config`` (a ControllerConfig, a
    controller TOML, or None for ``sim_configs/controller.toml``) and return its summary
    (``handover demo --json``'s keys). Raises :class:`ScenarioFailed` naming the scenario and
    the outcome, or the first difference of its states, when it did not pass; a file that
    does not load raises :class:`ConfigError` as the demo does."""
    from handover.episode import EpisodeOptions, load_controller_config, run_episode
    from handover.world.scenario import load_scenario

    loaded = load_scenario(scenario)
    if config is None or not isinstance(config, ControllerConfig):
        config = load_controller_config(None if config is None else Path(config))
    summary = run_episode(loaded, EpisodeOptions(controller=config, write=False, progress=False))
    if not summary["passed"]:
        raise ScenarioFailed(failure_message(summary))
    return summary


def failure_message(summary: dict[str, Any]) -> str:
    """Why an episode's summary did not pass: the outcome, or the first difference of its
    states (both when both differ)."""
    reasons = []
    if summary["outcome"] != summary["expected"]:
        reasons.append(f"outcome {summary['outcome']} (expected {summary['expected']})")
    if summary.get("path_difference"):
        reasons.append(str(summary["path_difference"]))
    return f"{summary['scenario']}: " + "; ".join(reasons or ["did not pass"])
