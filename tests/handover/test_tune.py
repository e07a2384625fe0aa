"""handover tune on a tiny population: it picks the clearly better setting, worker count never
changes a result, and a failing episode written out replays to the same outcome."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from behaviors.config import ControllerConfig
from handover.cli import main
from handover.config import load_dataclass
from handover.episode import load_controller_config
from handover.tune.population import load_population
from handover.tune.sweep import (
    EpisodeResult,
    SearchGrid,
    SweepJob,
    Thresholds,
    load_grid,
    run_local,
    with_current,
)

#: Cooperative people only: they grab soon and take 60-90 % of the weight.
TINY_POPULATION = """
name = "tiny"
[episode]
release_window_s = 2.0
[timing]
reach_s = { low = 0.4, high = 0.6 }
[payload]
mass_kg = { low = 0.4, high = 1.0 }
[first]
p_tap = 0.0
p_touch = 0.0
p_slip = 0.0
[grab]
p_regrab = 0.0
[take]
delay_s = { low = 0.2, high = 0.3 }
p_pull = 0.0
p_pull_and_load = 0.0
share = { low = 0.6, high = 0.9 }
[leave]
p_no_show = 0.0
[bump]
p_bump = 0.0
"""
#: Two settings: the shipped gate (so no third "current" candidate joins), and one that
#: waits longer than the episode lasts.
_SHIPPED = Thresholds.of(load_controller_config(None))
GRID = f"""
min_load_share = [{_SHIPPED.min_load_share}]
min_pull_n = [{_SHIPPED.min_pull_n}]
dwell_s = [{_SHIPPED.dwell_s}, 2.5]
grace_s = [{_SHIPPED.grace_s}]
"""
EPISODES = 3
SEED = 5


@pytest.fixture(scope="module")
def tuned(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, str]:
    root = tmp_path_factory.mktemp("tune")
    (root / "tiny.toml").write_text(TINY_POPULATION)
    (root / "grid.toml").write_text(GRID)
    argv = ["tune", "--population", str(root / "tiny.toml"), "--grid", str(root / "grid.toml")]
    argv += ["--episodes", str(EPISODES), "--seed", str(SEED), "--workers", "2"]
    argv += ["--json", "--out", str(root / "out")]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    assert code == 0, err.getvalue()
    return root, json.loads(out.getvalue()), err.getvalue()


def _one_worker_results(root: Path) -> list[EpisodeResult]:
    grid = load_grid(root / "grid.toml", load_controller_config(None))
    job = SweepJob(
        load_population(root / "tiny.toml"),
        load_controller_config(None),
        tuple(grid.candidates()),
        EPISODES,
        SEED,
    )
    return run_local(job, workers=1)


def test_tuner_picks_the_clearly_better_setting(tuned: tuple[Path, dict, str]) -> None:
    root, payload, err = tuned
    assert payload["episodes"] == EPISODES
    assert set(payload) == {"candidates", "recommended", "current", "episodes", "elapsed_s"}
    assert payload["elapsed_s"] > 0.0
    good, bad = payload["candidates"]
    assert payload["current"] == good  # the shipped controller.toml's gate, measured too
    keys = {"thresholds", "drop_rate", "false_release_rate", "kept_rate"}
    keys |= {"drop_rate_upper95", "false_release_rate_upper95"}
    keys |= {"latency_p50_s", "latency_p95_s", "tug_p50_s"}
    assert set(good) == set(bad) == keys
    assert good["drop_rate_upper95"] > good["drop_rate"] == 0.0  # 3 takers bound little
    assert bad["kept_rate"] == 1.0  # nobody holds on that long
    assert good["kept_rate"] == 0.0 and good["drop_rate"] == 0.0
    assert good["false_release_rate"] == 0.0
    assert 0.0 < good["latency_p50_s"] <= good["latency_p95_s"] < good["tug_p50_s"] + 1.0
    assert payload["recommended"] == {**good, "safe": True}
    # The recommended thresholds, as a controller configuration the demo loads.
    config = load_dataclass(ControllerConfig, root / "out" / "controller.toml")
    assert config.gate.min_load_share == good["thresholds"]["min_load_share"]
    assert config.gestures.grace_s == good["thresholds"]["grace_s"]
    assert (root / "out" / "pareto.png").stat().st_size > 10_000
    report = (root / "out" / "report.md").read_text()
    assert f"dwell {_SHIPPED.dwell_s * 1000:.0f} ms" in report
    assert "## The configuration run now" in report and "is the recommendation" in report
    assert "tune: [" in err  # the progress bar went to stderr


def test_one_and_two_workers_give_identical_results(tuned: tuple[Path, dict, str]) -> None:
    root, payload, _ = tuned
    results = _one_worker_results(root)
    from handover.tune.report import candidate_metrics

    candidates = load_grid(root / "grid.toml", load_controller_config(None)).candidates()
    one = [
        candidate_metrics(t, [r for r in results if r.candidate == c]).as_json()
        for c, t in enumerate(candidates)
    ]
    assert one == payload["candidates"]
    # Written failures: exactly the failing episodes of the one-worker run.
    written = sorted(p.stem for p in (root / "out" / "failures").rglob("takers*.toml"))
    written += sorted(p.stem for p in (root / "out" / "failures").rglob("tiny-*.toml"))
    assert sorted(written) == sorted(r.scenario for r in results if r.failed)


def test_failing_episode_replays_to_the_same_outcome(
    tuned: tuple[Path, dict, str], capsys: pytest.CaptureFixture[str]
) -> None:
    root, _, _ = tuned
    folder = root / "out" / "failures" / "c01"
    scenario = sorted(folder.glob("tiny-*.toml"))[0]
    code = main(
        ["demo", "--scenario", str(scenario), "--config", str(folder / "controller.toml")]
        + ["--json", "--out", str(root / "replay")]
    )
    out, err = capsys.readouterr()
    assert code == 1, err  # the outcome differs from the expectation, as in the sweep
    summary = json.loads(out)
    assert (summary["outcome"], summary["expected"]) == ("kept", "released")


def test_exact_mode_gives_the_same_sweep(tuned: tuple[Path, dict, str]) -> None:
    root, payload, _ = tuned
    argv = ["tune", "--population", str(root / "tiny.toml"), "--grid", str(root / "grid.toml")]
    argv += ["--episodes", str(EPISODES), "--seed", str(SEED), "--workers", "1", "--exact"]
    argv += ["--json", "--out", str(root / "exact")]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    assert code == 0, err.getvalue()
    assert "each its own episode" in err.getvalue()
    exact_payload = json.loads(out.getvalue())
    exact_payload.pop("elapsed_s")  # the wall time is the one figure allowed to differ
    assert exact_payload == {k: v for k, v in payload.items() if k != "elapsed_s"}
    fast = sorted(p.relative_to(root / "out") for p in (root / "out" / "failures").rglob("*"))
    exact = sorted(p.relative_to(root / "exact") for p in (root / "exact" / "failures").rglob("*"))
    assert fast == exact


def test_a_grid_file_without_a_dimension_keeps_the_shipped_value(tmp_path: Path) -> None:
    base = load_controller_config(None)
    (tmp_path / "grid.toml").write_text(GRID)  # four keys: no min_lift_n
    grid = load_grid(tmp_path / "grid.toml", base)
    assert grid.min_lift_n == (base.gate.min_lift_n,) and grid.dwell_s == (_SHIPPED.dwell_s, 2.5)
    (tmp_path / "lift.toml").write_text(GRID + "min_lift_n = [0.5, 0.8]\n")
    assert [c.min_lift_n for c in load_grid(tmp_path / "lift.toml", base).candidates()] == [
        0.5,
        0.8,
        0.5,
        0.8,
    ]


def test_the_configuration_run_now_joins_the_candidates_once() -> None:
    base = load_controller_config(None)
    shipped = Thresholds.of(base)
    # The default grid holds the shipped gate: it is measured once, at its grid index.
    default = SearchGrid().candidates()
    assert with_current(default, base) == (tuple(default), default.index(shipped))
    grid = SearchGrid(grace_s=(0.15, 0.3))  # brackets the shipped gate without containing it
    assert shipped not in grid.candidates()
    candidates, current = with_current(grid.candidates(), base)
    assert len(candidates) == 33 and current == 32 and candidates[current] == shipped
    assert list(candidates[:32]) == grid.candidates()  # the grid's indices are unchanged
    inside = SearchGrid(
        min_load_share=(shipped.min_load_share, 0.25),
        min_pull_n=(shipped.min_pull_n,),
        dwell_s=(shipped.dwell_s,),
        grace_s=(shipped.grace_s,),
        min_lift_n=(shipped.min_lift_n,),
    )
    assert with_current(inside.candidates(), base) == (tuple(inside.candidates()), 0)


def test_the_report_sets_the_configuration_run_now_against_the_recommendation() -> None:
    from handover.tune.report import candidate_metrics, recommend, report_markdown

    def result(candidate: int, index: int, outcome: str, take: float, cmd: float) -> EpisodeResult:
        return EpisodeResult(candidate, index, f"p{index}", "released", outcome, take, cmd,
                             cmd + 0.2, cmd - take, None)  # fmt: skip

    safe = Thresholds(0.4, 2.0, 0.08, 0.15, 2.0)
    shipped = Thresholds.of(load_controller_config(None))
    metrics = [
        candidate_metrics(safe, [result(0, i, "released", 5.0, 5.4) for i in range(4)]),
        # The shipped gate opens before the take for one of the four people: dropped.
        candidate_metrics(
            shipped,
            [result(1, 0, "dropped", 5.0, 4.8)]
            + [result(1, i, "released", 5.0, 5.2) for i in range(1, 4)],
        ),
    ]
    chosen = recommend(metrics)
    assert chosen == 0
    text = report_markdown(metrics, chosen, [0, 1], load_population(None), 7, {}, current=1)
    section = text.split("## The configuration run now")[1].split("##")[0]
    assert "c01" in section and "drop rate 25.00 %" in section
    assert "1 unsafe episodes against the recommendation's 0" in section
    assert "| c01 |" in text and "yes, current |" in text


def test_a_given_configuration_is_what_the_candidates_change_and_is_measured_as_current(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "tiny.toml").write_text(TINY_POPULATION)
    (tmp_path / "grid.toml").write_text(GRID)
    (tmp_path / "mine.toml").write_text("[gate]\ndwell_s = 0.1\nmin_lift_n = 1.5\n")
    argv = [
        "tune",
        "--population",
        str(tmp_path / "tiny.toml"),
        "--grid",
        str(tmp_path / "grid.toml"),
    ]
    argv += ["--config", str(tmp_path / "mine.toml"), "--episodes", "2", "--seed", str(SEED)]
    argv += ["--workers", "1", "--json", "--out", str(tmp_path / "out")]
    assert main(argv) == 0
    payload = json.loads(capsys.readouterr().out)
    # The grid's dimensions without a key take the given file's values (lift 1.5 N), and
    # the file's own thresholds (dwell 0.1 s is not in the grid) join as a third candidate.
    lifts = {c["thresholds"]["min_lift_n"] for c in payload["candidates"]}
    assert lifts == {1.5} and len(payload["candidates"]) == 3
    assert payload["current"] == payload["candidates"][2]
    assert payload["current"]["thresholds"]["dwell_s"] == 0.1
    written = load_dataclass(ControllerConfig, tmp_path / "out" / "controller.toml")
    assert written.gate.min_lift_n == 1.5  # the recommendation applied to the given file


def test_the_holdout_runs_the_recommendation_on_people_of_another_seed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from handover.tune.report import candidate_metrics

    (tmp_path / "tiny.toml").write_text(TINY_POPULATION)
    (tmp_path / "grid.toml").write_text(GRID)
    argv = ["tune", "--population", str(tmp_path / "tiny.toml"), "--grid"]
    argv += [str(tmp_path / "grid.toml"), "--episodes", "2", "--seed", str(SEED)]
    argv += ["--holdout-seed", str(SEED + 1), "--workers", "1", "--json"]
    argv += ["--out", str(tmp_path / "out")]
    assert main(argv) == 0
    captured = capsys.readouterr()
    payload = json.loads(captured.out)
    holdout = payload["holdout"]
    assert holdout["seed"] == SEED + 1 and holdout["safe"] is True
    # The shipped gate is both the recommendation and the configuration run now: it runs
    # once, over the other seed's people, with the figures a sweep of them alone gives.
    shipped = Thresholds.of(load_controller_config(None))
    assert payload["recommended"]["thresholds"] == shipped.as_dict()
    job = SweepJob(
        load_population(tmp_path / "tiny.toml"),
        load_controller_config(None),
        (shipped,),
        2,
        SEED + 1,
    )
    alone = candidate_metrics(shipped, run_local(job, workers=1)).as_json()
    assert holdout["recommended"] == holdout["current"] == alone
    assert "tune: holdout, 1 candidates x 2 takers of seed 6" in captured.err
    report = (tmp_path / "out" / "report.md").read_text()
    assert f"## Out of sample: 2 takers of seed {SEED + 1}" in report
    header = (tmp_path / "out" / "controller.toml").read_text().split("[gate]")[0]
    assert f"# Out of sample (2 takers of seed {SEED + 1}): drop 0.00 %" in header


def test_a_holdout_of_the_same_seed_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["tune", "--episodes", "1", "--seed", "3", "--holdout-seed", "3"]
    assert main(argv + ["--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--holdout-seed must differ from --seed (both 3)" in err
    assert main(["tune", "--holdout-seed", "-1", "--out", str(tmp_path)]) == 2
    assert "--holdout-seed must be >= 0 (got -1)" in capsys.readouterr().err


def test_a_recommendation_unsafe_out_of_sample_is_said_so() -> None:
    from handover.tune.report import Holdout, candidate_metrics, holdout_summary, report_markdown

    def result(candidate: int, index: int, outcome: str, cmd: float) -> EpisodeResult:
        return EpisodeResult(candidate, index, f"p{index}", "released", outcome, 5.0, cmd,
                             cmd + 0.2, cmd - 5.0, None)  # fmt: skip

    rec, cur = Thresholds(0.1, 2.5, 0.02, 0.2, 1.5), Thresholds.of(load_controller_config(None))
    sweep = [
        candidate_metrics(rec, [result(0, i, "released", 5.2) for i in range(4)]),
        candidate_metrics(cur, [result(1, i, "released", 5.3) for i in range(4)]),
    ]
    # On the other seed the recommendation opens before one person's take: dropped.
    held_out = [
        candidate_metrics(rec, [result(0, 0, "dropped", 4.9)] + [result(0, 1, "released", 5.2)]),
        candidate_metrics(cur, [result(1, i, "released", 5.3) for i in range(2)]),
    ]
    holdout = Holdout(9, held_out, [0, 1], {0: 1})
    assert holdout.safe is False and holdout.as_json()["safe"] is False
    assert holdout.as_json()["current"] == held_out[1].as_json()
    text = holdout_summary(holdout)
    assert "drop 50.00 %" in text and "NOT SAFE out of sample: 1 unsafe episodes" in text
    report = report_markdown(sweep, 0, [0, 1], load_population(None), 7, {}, 1, holdout)
    section = report.split("## Out of sample: 2 takers of seed 9")[1].split("## Candidates")[0]
    assert "| c00 | recommended | 50.00 %" in section and "| c01 | current | 0.00 %" in section
    both = "`holdout/failures/c00/` (the recommendation) and `holdout/failures/c01/`"
    assert both in section
    # One candidate when the recommendation is the configuration run now: one folder.
    alone = Holdout(9, held_out[:1], [0], {0: 1})
    text = report_markdown(sweep, 0, [0, 1], load_population(None), 7, {}, 0, alone)
    assert "| c00 | recommended, current |" in text and "c01/" not in text
