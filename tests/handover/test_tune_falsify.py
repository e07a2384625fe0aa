"""The tuner's safety figures: the Clopper-Pearson bound, the falsifier's search, the verdict.

The search is checked on toy objectives over its numbers (an unsafe region injected into a
safe space, and a space with none) and on simulated takers: a narrowed population around the
firm regrabs whose grip wobble made the 10 N/s fast take (0.5 N in 50 ms) open the gripper
before the take; the tuner's NOT SAFE verdict and ``--strict`` on a sweep that drops."""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binom

from handover.cli import main
from handover.episode import load_controller_config
from handover.tune.falsify import (
    DRAWS,
    Evaluation,
    UniformDraws,
    findings,
    search,
    taker_mapping,
)
from handover.tune.population import load_population, sample_mapping
from handover.tune.report import Holdout, candidate_metrics, upper95
from handover.tune.run import verdict_safe
from handover.tune.sweep import EpisodeResult, Thresholds


def test_the_upper_bound_is_clopper_pearsons_on_known_counts() -> None:
    # None seen in n: the bound solves (1 - p)^n = 0.05.
    for n in (2000, 10000):
        assert upper95(0, n) == pytest.approx(1.0 - 0.05 ** (1.0 / n), rel=1e-6)
    assert round(upper95(0, 2000) * 100, 2) == 0.15  # the 0.15 % of docs
    assert round(upper95(0, 10000) * 100, 2) == 0.03  # the 0.03 % of docs
    # k seen: at the bound, k or fewer happen with probability 5 %.
    for k, n in ((3, 2000), (1, 50), (17, 400)):
        p = upper95(k, n)
        assert binom.cdf(k, n, p) == pytest.approx(0.05, abs=1e-6)
        assert p > k / n
    assert upper95(5, 5) == 1.0 and upper95(0, 0) == 1.0


def test_the_metrics_carry_the_bounds() -> None:
    def result(index: int, outcome: str, cmd: float) -> EpisodeResult:
        return EpisodeResult(0, index, f"p{index}", "released", outcome, 5.0, cmd, cmd + 0.2,
                             cmd - 5.0, None)  # fmt: skip

    t = Thresholds.of(load_controller_config(None))
    results = [result(0, "dropped", 4.9)] + [result(i, "released", 5.2) for i in range(1, 40)]
    m = candidate_metrics(t, results)
    payload = m.as_json()
    assert payload["drop_rate"] == 0.025 and payload["false_release_rate"] == 0.025
    assert payload["drop_rate_upper95"] == upper95(1, 40) == payload["false_release_rate_upper95"]


def test_the_numbers_of_a_plain_generator_make_the_sampled_taker() -> None:
    population = load_population(None)
    for index in (0, 17):
        numbers = np.random.default_rng([3, index]).random(DRAWS)
        drawn = sample_mapping(population, index, 3, rng=UniformDraws(numbers, [0]))
        assert drawn == sample_mapping(population, index, 3)
    # Any numbers in [0, 1] make a taker within the population's ranges.
    mapping = taker_mapping(population, np.ones(DRAWS), 0, 4)
    assert mapping["payload"]["mass_kg"] == population.payload.mass_kg.high
    assert mapping["handover"]["pick_position_m"] == mapping["handover"]["position_m"]


def _toy(margin_of: object) -> object:
    """A batch evaluator over the numbers alone: one candidate, unsafe where the margin <= 0."""

    def run_batch(batch: list[tuple[int, np.ndarray]]) -> list[Evaluation]:
        out = []
        for index, u in batch:
            m = float(margin_of(u))  # type: ignore[operator]
            outcome = "dropped" if m <= 0.0 else "released"
            r = EpisodeResult(0, index, f"toy-{index}", "released", outcome, 1.0, 1.1, 1.3,
                              0.1, None)  # fmt: skip
            out.append(Evaluation(index, u, (r,), (m,)))
        return out[::-1]  # any order

    return run_batch


def _box_margin(u: np.ndarray) -> float:
    """Distance outside a corner box of side 0.08 in three of the numbers (0.05 % of the
    space: a plain sample finds it once in 2,000): at most 0 inside it."""
    return float(max(0.92 - u[3], u[11] - 0.08, 0.92 - u[20]))


def test_the_search_finds_an_unsafe_region_a_plain_sample_misses() -> None:
    budget = 320
    found = findings(search(1, budget, 5, _toy(_box_margin)), 1)[0]  # type: ignore[arg-type]
    assert found.evaluated == budget
    assert found.unsafe and found.worst_margin <= 0.0
    assert found.worst is not None and _box_margin(found.worst.u) == found.worst_margin
    # The same budget of plain samples (the search's first batch alone, repeated) does not.
    rng = np.random.default_rng([5, 0xFA151F])
    assert min(_box_margin(rng.random(DRAWS)) for _ in range(budget)) > 0.0


def test_the_search_finds_nothing_where_nothing_is_unsafe() -> None:
    found = findings(search(1, 160, 5, _toy(lambda u: 0.01 + _box_margin(u) ** 2)), 1)[0]  # type: ignore[arg-type]
    assert not found.unsafe and 0.01 <= found.worst_margin < 0.05  # it went close


def test_the_search_is_the_same_for_a_seed() -> None:
    a = search(1, 48, 2, _toy(_box_margin))  # type: ignore[arg-type]
    b = search(1, 48, 2, _toy(_box_margin))  # type: ignore[arg-type]
    assert [e.margins for e in a] == [e.margins for e in b]
    assert [e.index for e in a] == list(range(48))


def test_the_verdict_is_safe_only_if_nothing_found_an_unsafe_episode() -> None:
    def result(outcome: str, cmd: float) -> EpisodeResult:
        return EpisodeResult(0, 0, "p", "released", outcome, 5.0, cmd, cmd + 0.2, cmd - 5.0,
                             None)  # fmt: skip

    t = Thresholds.of(load_controller_config(None))
    clean = candidate_metrics(t, [result("released", 5.2)])
    dropped = candidate_metrics(t, [result("dropped", 4.9)])
    assert verdict_safe(clean, None, None, 0)
    assert not verdict_safe(dropped, None, None, 0)
    assert not verdict_safe(clean, Holdout(9, [dropped], [0], {0: 1}), None, 0)
    assert verdict_safe(clean, Holdout(9, [clean], [0], {}), None, 0)


TINY = """
name = "tiny"
[episode]
release_window_s = 1.5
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
delay_s = { low = 0.5, high = 0.6 }
p_pull = 0.0
p_pull_and_load = 0.0
p_insist = 0.0
[leave]
p_no_show = 0.0
[bump]
p_bump = 0.0
"""
#: A gate that opens on almost any grab held for 20 ms: before the take.
RECKLESS = """
min_load_share = [0.01]
min_pull_n = [0.01]
dwell_s = [0.02]
grace_s = [0.2]
min_lift_n = [0.01]
"""


def test_a_sweep_that_drops_writes_not_safe_and_strict_exits_1(tmp_path: Path) -> None:
    (tmp_path / "tiny.toml").write_text(TINY)
    (tmp_path / "grid.toml").write_text(RECKLESS)
    (tmp_path / "mine.toml").write_text(
        "[gate]\nmin_load_share = 0.01\nmin_pull_n = 0.01\nmin_lift_n = 0.01\n"
    )
    argv = ["tune", "--population", str(tmp_path / "tiny.toml"), "--grid"]
    argv += [str(tmp_path / "grid.toml"), "--config", str(tmp_path / "mine.toml")]
    argv += ["--episodes", "2", "--seed", "3", "--workers", "1", "--json"]
    codes = []
    for extra in ([], ["--strict"]):
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            codes.append(main([*argv, "--out", str(tmp_path / f"out{len(extra)}"), *extra]))
        payload = json.loads(out.getvalue())
        assert payload["recommended"]["safe"] is False
        assert payload["recommended"]["false_release_rate"] == 1.0  # before every take
        assert "NOT SAFE" in err.getvalue()
    assert codes == [0, 1]  # the exit codes stay; --strict makes NOT SAFE a failure
    header = (tmp_path / "out0" / "controller.toml").read_text().split("[gate]")[0]
    assert header.startswith("# !!!") and "# NOT SAFE: " in header
    assert "**NOT SAFE**" in (tmp_path / "out0" / "report.md").read_text()


def test_budget_needs_falsify(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tune", "--budget", "10", "--out", str(tmp_path)]) == 2
    assert "--budget is the falsifier's: it needs --falsify" in capsys.readouterr().err


def test_margin_is_at_most_zero_exactly_when_unsafe() -> None:
    from handover.tune.falsify import episode_margin
    from handover.tune.shared import GateReplay

    gate = load_controller_config(None).gate
    replay = GateReplay(gate, margin=True)
    # A grab whose pull rises to the threshold before any take: the gate opens.
    for k in range(30):
        t = 1.0 + 0.002 * k
        replay.feed(k, t, k == 0, (True, 0.0, 0.0, 0.2 * k, math.nan), before_take=True)
    assert replay.release_k is not None and replay.peak_before_take >= 1.0
    unsafe = EpisodeResult(0, 0, "p", "released", "dropped", None, 1.03, 1.2, None, None)
    assert episode_margin(unsafe, replay) <= 0.0
    calm = GateReplay(gate, margin=True)
    for k in range(30):
        calm.feed(k, 1.0 + 0.002 * k, k == 0, (True, 0.0, 0.0, 1.5, math.nan), True)
    kept = EpisodeResult(0, 0, "p", "released", "kept", None, None, None, None, None)
    assert calm.release_k is None and episode_margin(kept, calm) == pytest.approx(0.5)


#: Firm regrabs of 0.4-0.7 kg objects whose take comes late: where the grip's own wobble
#: swung the lift at 12-13 N/s before any take (seed 8's takers 983 and 1486 of the
#: shipped population regrab with 13.5-13.9 N on 0.42-0.64 kg), narrowed so that a small
#: budget covers it.
FIRM_REGRABS = """
name = "firm"
[episode]
release_window_s = 1.0
[timing]
reach_s = { low = 0.4, high = 0.6 }
[payload]
mass_kg = { low = 0.4, high = 0.7 }
[first]
p_tap = 0.0
p_touch = 0.0
p_slip = 0.0
[grab]
force_n = { low = 13.0, high = 15.0 }
p_regrab = 1.0
regrab_hold_s = { low = 0.9, high = 1.3 }
regrab_pause_s = { low = 0.5, high = 1.0 }
[take]
delay_s = { low = 0.5, high = 0.7 }
p_pull = 0.0
p_pull_and_load = 0.0
p_insist = 0.0
[leave]
p_no_show = 0.0
[bump]
p_bump = 0.0
"""


def test_the_falsifier_finds_the_old_fast_take_unsafe_and_not_the_shipped_one(
    tmp_path: Path,
) -> None:
    from dataclasses import replace

    from handover.tune.falsify import FalsifyJob, run_falsifier

    (tmp_path / "firm.toml").write_text(FIRM_REGRABS)
    base = load_controller_config(None)
    shipped = Thresholds.of(base)
    old = replace(shipped, fast_rise_n=0.5, fast_window_s=0.05)  # 10 N/s over 50 ms
    job = FalsifyJob(load_population(tmp_path / "firm.toml"), base, (old, shipped), 0)
    found_old, found_shipped = run_falsifier(job, 32, workers=2)
    assert found_old.evaluated == found_shipped.evaluated == 32
    assert found_old.unsafe and found_old.worst_margin <= 0.0
    unsafe = found_old.unsafe[0].results[0]
    assert unsafe.false_release  # released before the take
    assert not found_shipped.unsafe and found_shipped.worst_margin > 0.0
