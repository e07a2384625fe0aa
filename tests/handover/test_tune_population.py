"""The taker population: validated, deterministic, and every sampled person is a scenario
file that loads back to the same Scenario."""

from __future__ import annotations

import importlib.util
import math
from dataclasses import replace
from pathlib import Path

import pytest

from behaviors.config import ControllerConfig
from handover.cli import main
from handover.config import SIM_CONFIGS
from handover.errors import ConfigError
from handover.tune.population import (
    Dist,
    load_population,
    sample_mapping,
    sample_scenario,
    scenario_toml,
)
from handover.tune.report import CandidateMetrics, candidate_metrics, pareto_front, recommend
from handover.tune.sweep import GRID_FIELDS, EpisodeResult, SearchGrid, Thresholds
from handover.world.scenario import load_scenario

POPULATION = load_population()


def test_same_seed_and_index_same_person_others_differ() -> None:
    assert sample_scenario(POPULATION, 7, 3) == sample_scenario(POPULATION, 7, 3)
    assert sample_scenario(POPULATION, 7, 3) != sample_scenario(POPULATION, 8, 3)
    assert sample_scenario(POPULATION, 7, 3) != sample_scenario(POPULATION, 7, 4)


def test_written_person_loads_back_bit_for_bit(tmp_path: Path) -> None:
    for index in range(40):
        mapping = sample_mapping(POPULATION, index, 11)
        path = tmp_path / f"{mapping['name']}.toml"
        path.write_text(scenario_toml(mapping, "a sampled taker"))
        assert load_scenario(path) == sample_scenario(POPULATION, index, 11)


def test_expectation_follows_the_ground_truth_rule() -> None:
    """Released exactly when the last grab carries a take_load or pull; kept otherwise."""
    expects = set()
    for index in range(300):
        s = sample_scenario(POPULATION, index, 0)
        gestures = [a.gesture for a in s.taker.actions]
        takes = "take_load" in gestures or "pull" in gestures
        assert s.expect == ("released" if takes else "kept"), gestures
        assert 0.1 <= s.payload.mass_kg <= 3.0
        expects.add(s.expect)
    assert expects == {"released", "kept"}  # the population has both kinds of people


def test_a_lifter_the_robot_holds_on_to_tugs_and_nothing_else_changes() -> None:
    """With p_insist = 1 every lift-only taker pulls away from the robot insist_after_s
    after the lift began, until the episode's end; with 0 nobody does, and every other
    action and draw of each person is the same either way (the tug is drawn last)."""
    take = POPULATION.take
    always = replace(POPULATION, take=replace(take, p_insist=1.0))
    never = replace(POPULATION, take=replace(take, p_insist=0.0))
    tuggers = 0
    for index in range(120):
        a, b = sample_mapping(always, index, 5), sample_mapping(never, index, 5)
        acts_a, acts_b = a["taker"]["actions"], b["taker"]["actions"]
        assert a["time_limit_s"] == b["time_limit_s"] and acts_a[: len(acts_b)] == acts_b
        gestures = [act["gesture"] for act in acts_b]
        if "take_load" in gestures and "pull" not in gestures:
            tug, lift = acts_a[-1], acts_b[-1]
            assert len(acts_a) == len(acts_b) + 1 and tug["gesture"] == "pull"
            after = tug["at_s"] - lift["at_s"]
            assert take.insist_after_s.low - 1e-3 <= after <= take.insist_after_s.high + 1e-3
            assert take.insist_pull_n.low <= tug["force_n"] <= take.insist_pull_n.high
            away = [
                c / math.hypot(*a["handover"]["position_m"][:2])
                for c in a["handover"]["position_m"][:2]
            ]
            assert tug["direction"][0] * away[0] + tug["direction"][1] * away[1] > 0.5
            tuggers += 1
            sample_scenario(always, index, 5)  # a valid scenario: the pull is inside the grab
        else:
            assert acts_a == acts_b
    assert tuggers > 30


def test_population_draws_stay_in_bounds() -> None:
    import numpy as np

    rng = np.random.default_rng(0)
    for dist in (Dist(0.1, 3.0, "log_uniform"), Dist(0.4, 3.0, "triangular", 0.8), Dist(2, 2)):
        draws = [dist.draw(rng) for _ in range(500)]
        assert min(draws) >= dist.low and max(draws) <= dist.high


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("[take]\nshare = { low = 0.4, high = 1.5 }\n", "take.share"),
        ("[payload]\nmass_kg = { low = 0.5, high = 0.2 }\n", "payload.mass_kg.high"),
        ("[first]\np_tap = 0.5\np_touch = 0.4\np_slip = 0.3\n", "first.p_slip"),
        ("[leave]\np_no_show = 1.2\n", "leave.p_no_show"),
        ("[take]\np_insist = 1.5\n", "take.p_insist"),
        ("[take]\ninsist_after_s = { low = 0.0, high = 1.0 }\n", "take.insist_after_s"),
        ("[grab]\nforce = { low = 1.0, high = 2.0 }\n", "grab.force"),
        ('[timing]\nreach_s = { low = 0.4, high = 3.0, kind = "triangular" }\n', "mode"),
    ],
)
def test_population_errors_name_the_field(tmp_path: Path, text: str, field: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_population(path)
    assert field in err.value.field
    assert str(path) in str(err.value)


def test_bad_population_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[bump]\np_bump = -0.1\n")
    assert main(["tune", "--population", str(path), "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "bump.p_bump" in err


def test_bad_grid_names_the_field(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "grid.toml"
    path.write_text("min_load_share = [0.3, 1.5]\n")
    assert main(["tune", "--grid", str(path), "--episodes", "1"]) == 2
    assert "min_load_share" in capsys.readouterr().err


@pytest.mark.skipif(importlib.util.find_spec("ray") is not None, reason="ray is installed")
def test_ray_missing_is_one_clear_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["tune", "--ray", "auto", "--episodes", "1", "--out", str(tmp_path / "o")])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    assert "pip install 'haptic-handover[ray]'" in err
    assert not (tmp_path / "o").exists()  # failed before any work


def test_default_grid_and_shipped_population_load() -> None:
    grid = SearchGrid()
    candidates = grid.candidates()
    sizes = [len(getattr(grid, name)) or 1 for name in GRID_FIELDS]  # empty: the config's
    assert len(candidates) == len(set(candidates)) == math.prod(sizes) == 32
    shipped = ControllerConfig().gate
    assert {(c.fast_rise_n, c.fast_window_s) for c in candidates} == {
        (shipped.fast_rise_n, shipped.fast_window_s)
    }
    assert {c.min_lift_n for c in candidates} == set(grid.min_lift_n)
    assert all(c.apply(ControllerConfig()).gate.min_lift_n == c.min_lift_n for c in candidates)
    assert load_population(SIM_CONFIGS / "takers.toml") == POPULATION


def _result(index: int, **kw: object) -> EpisodeResult:
    fields: dict[str, object] = dict(
        candidate=0,
        index=index,
        scenario=f"p{index}",
        expect="released",
        outcome="released",
        t_take_start=5.0,
        t_release_cmd=5.2,
        t_released=5.5,
        release_latency_s=0.2,
        fault_reason=None,
    )
    fields.update(kw)
    return EpisodeResult(**fields)  # type: ignore[arg-type]


def test_metrics_count_false_releases_drops_and_kept() -> None:
    results = [
        _result(0),
        _result(1, t_take_start=None, release_latency_s=None, outcome="dropped"),  # empty grab
        _result(2, t_release_cmd=4.0, release_latency_s=-1.0),  # before the take began
        _result(3, outcome="kept", t_release_cmd=None, t_released=None, release_latency_s=None),
    ]
    m = candidate_metrics(Thresholds(0.3, 3.0, 0.06, 0.2), results)
    assert (m.drop_rate, m.false_release_rate, m.kept_rate) == (0.25, 0.5, 0.25)
    assert m.latency_p50_s == 0.2  # only the release that followed a take
    assert m.tug_p50_s == pytest.approx(0.5)
    assert m.unsafe == 2 and m.failures == 3


def _metrics(unsafe: int, kept: int, p50: float | None, p95: float | None) -> CandidateMetrics:
    n = 100
    return CandidateMetrics(
        Thresholds(0.3, 3.0, 0.06, 0.2),
        n,
        unsafe / n,
        unsafe / n,
        kept / n,
        p50,
        p95,
        p50,
        unsafe=unsafe,
        kept=kept,
        failures=unsafe + kept,
        faults=0,
    )


def test_choice_is_safety_first_then_kept_then_latency() -> None:
    fast_unsafe = _metrics(1, 0, 0.1, 0.2)
    slow_safe_kept = _metrics(0, 3, 0.2, 0.3)
    safe_slower = _metrics(0, 1, 0.3, 0.5)
    safe_faster = _metrics(0, 1, 0.25, 0.4)
    never = _metrics(0, 90, None, None)
    metrics = [fast_unsafe, slow_safe_kept, safe_slower, safe_faster, never]
    assert recommend(metrics) == 3
    front = pareto_front(metrics)
    assert 3 in front and 0 in front  # the fastest is on the front, though unsafe
    assert 2 not in front  # safe_faster beats it on every objective
