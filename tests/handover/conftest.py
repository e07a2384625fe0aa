"""Fixtures shared by the handover tests: a short recorded episode for the viewers."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from handover.episode import EpisodeOptions, run_episode
from handover.world.scenario import load_scenario

#: The cooperative episode up to just after the gate opened (engaged 4.9 s, release 5.35 s):
#: transport, presenting, the grab and the take are in it.
SHORT_EPISODE_S = 5.6


@pytest.fixture(scope="session")
def short_handover_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``episode.mcap`` of the cooperative scenario cut at :data:`SHORT_EPISODE_S`."""
    out = tmp_path_factory.mktemp("short-handover")
    scenario = dataclasses.replace(load_scenario("cooperative"), time_limit_s=SHORT_EPISODE_S)
    run_episode(scenario, EpisodeOptions(out_dir=out, progress=False))
    return out / "episode.mcap"
