"""A pytest plugin: ``pytest --scenarios DIR`` runs every scenario file of DIR as one test.

Enable it with ``-p handover.pytest_scenarios`` on the command line or
``pytest_plugins = ["handover.pytest_scenarios"]`` in the top-level ``conftest.py`` (this
repository's tests/conftest.py does). Each ``DIR/*.toml`` becomes one test named by the
scenario (``DIR/cooperative.toml::cooperative``) that runs its simulated episode and fails
with the outcome, or the first difference from its ``expect_states`` / ``forbid_states``
(:func:`handover.scenario_tests.check_scenario`). ``--scenarios`` may be given more than
once; ``--scenarios-config FILE`` runs them with another controller configuration. Without
test paths on the command line only the scenarios run; with paths, the scenarios join them.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("handover", "handover scenarios")
    group.addoption(
        "--scenarios",
        action="append",
        default=[],
        metavar="DIR",
        help="run every scenario file (*.toml) of DIR as one test (handover demo's check)",
    )
    group.addoption(
        "--scenarios-config",
        default=None,
        metavar="FILE",
        help="controller configuration TOML for --scenarios (default: sim_configs/controller.toml)",
    )


def _folders(config: pytest.Config) -> list[Path]:
    return [Path(d).resolve() for d in config.getoption("scenarios") or []]


def pytest_configure(config: pytest.Config) -> None:
    folders = _folders(config)
    if not folders:
        return
    for folder in folders:
        if not folder.is_dir():
            raise pytest.UsageError(f"--scenarios {folder}: no such folder")
    named = [str(f) for f in folders]
    if config.args_source is pytest.Config.ArgsSource.ARGS:
        config.args = [*config.args, *named]
    else:  # no test paths given: only the scenarios
        config.args = named


def pytest_collect_file(file_path: Path, parent: pytest.Collector) -> pytest.Collector | None:
    if file_path.suffix != ".toml":
        return None
    if file_path.resolve().parent not in _folders(parent.config):
        return None
    return ScenarioFile.from_parent(parent, path=file_path)


class ScenarioFile(pytest.File):
    """One scenario file: one test."""

    def collect(self) -> Iterator[pytest.Item]:
        from handover.scenario_tests import scenario_name

        yield ScenarioItem.from_parent(self, name=scenario_name(self.path))


class ScenarioItem(pytest.Item):
    """Runs one scenario's episode; fails with what differed."""

    def runtest(self) -> None:
        from handover.scenario_tests import check_scenario

        check_scenario(self.path, self.config.getoption("scenarios_config"))

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException], style: Any = None) -> Any:
        from handover.errors import ConfigError
        from handover.scenario_tests import ScenarioFailed

        if isinstance(excinfo.value, ScenarioFailed | ConfigError):
            return str(excinfo.value)
        return super().repr_failure(excinfo)

    def reportinfo(self) -> tuple[Path, int | None, str]:
        return self.path, None, f"scenario {self.name}"
