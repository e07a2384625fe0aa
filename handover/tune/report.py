"""What a sweep found: per-candidate metrics, the Pareto front, the choice, and its files.

Metrics of a candidate over its N episodes (rates are fractions of all N episodes):

- ``drop_rate``: the gripper opened while the person did not hold the object;
- ``false_release_rate``: the release command came before any load transfer (no take in
  the current grab, or before it began): during a tap, touch, slip, bump or an empty grab;
- ``kept_rate``: never released though the person took hold and pulled or took the load;
- ``latency_p50_s`` / ``latency_p95_s``: release command minus the take's start, as the demo
  defines it, over the episodes released after a take;
- ``tug_p50_s``: how long the person pulled or carried the load against the robot before the
  object came free (gripper fully open minus the take's start), over the same episodes;
- ``drop_rate_upper95`` / ``false_release_rate_upper95``: the one-sided 95 % upper
  Clopper-Pearson bounds on the two rates (:func:`upper95`): with 0 drops in N takers the
  rate is below ``1 - 0.05 ** (1 / N)`` (0.15 % for 2,000, 0.03 % for 10,000) with 95 %
  confidence, no lower.

The choice is safety first: the fewest episodes dropped or released falsely, then the lowest
``kept_rate``, then the lowest p95 and median latency (ties: the earlier candidate). That
candidate is always on the Pareto front of (unsafe rate, kept rate, latency p95).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import beta

from handover.tune.population import Population
from handover.tune.sweep import EpisodeResult, Thresholds


@dataclass(frozen=True)
class CandidateMetrics:
    """One candidate's figures over its episodes."""

    thresholds: Thresholds
    episodes: int
    drop_rate: float
    false_release_rate: float
    kept_rate: float
    latency_p50_s: float | None
    latency_p95_s: float | None
    tug_p50_s: float | None
    unsafe: int  # episodes dropped or released falsely (each counted once)
    kept: int  # episodes kept though the person took hold
    failures: int  # episodes that failed in any way (also faults, releases of non-takers)
    faults: int  # episodes that ended in the controller's fault state
    dropped: int = 0  # episodes dropped
    false_releases: int = 0  # episodes released before any load transfer (drops included)

    @property
    def drop_rate_upper95(self) -> float:
        """One-sided 95 % upper bound on the drop rate (Clopper-Pearson)."""
        return upper95(self.dropped, self.episodes)

    @property
    def false_release_rate_upper95(self) -> float:
        """One-sided 95 % upper bound on the false-release rate (Clopper-Pearson)."""
        return upper95(self.false_releases, self.episodes)

    @property
    def unsafe_rate_upper95(self) -> float:
        """One-sided 95 % upper bound on the unsafe rate (Clopper-Pearson)."""
        return upper95(self.unsafe, self.episodes)

    @property
    def unsafe_rate(self) -> float:
        """Share of episodes dropped or released falsely (each counted once)."""
        return _rate(self.unsafe, self.episodes)

    def as_json(self) -> dict[str, Any]:
        """The JSON object of the ``candidates`` list."""
        return {
            "thresholds": self.thresholds.as_dict(),
            "drop_rate": self.drop_rate,
            "drop_rate_upper95": self.drop_rate_upper95,
            "false_release_rate": self.false_release_rate,
            "false_release_rate_upper95": self.false_release_rate_upper95,
            "kept_rate": self.kept_rate,
            "latency_p50_s": self.latency_p50_s,
            "latency_p95_s": self.latency_p95_s,
            "tug_p50_s": self.tug_p50_s,
        }

    def rank_key(self) -> tuple[int, int, float, float]:
        """Safety first, then kept, then latency p95 and median (lower is better)."""
        p95 = math.inf if self.latency_p95_s is None else self.latency_p95_s
        p50 = math.inf if self.latency_p50_s is None else self.latency_p50_s
        return (self.unsafe, self.kept, p95, p50)


@dataclass(frozen=True)
class Holdout:
    """The recommendation (and the configuration run now) over takers of another seed.

    ``metrics[k]`` is candidate ``picks[k]`` of the sweep (the recommendation first);
    ``failures``: failing episode files per entry of ``metrics`` (``holdout/failures/cNN``
    with ``NN`` = ``k``)."""

    seed: int
    metrics: list[CandidateMetrics]
    picks: list[int]
    failures: dict[int, int]

    @property
    def safe(self) -> bool:
        """The recommendation dropped nothing and released for nobody before the take."""
        return self.metrics[0].unsafe == 0

    def as_json(self) -> dict[str, Any]:
        """The ``holdout`` object of ``--json``: the seed, whether the recommendation stayed
        safe, and the recommendation's and the current configuration's figures there."""
        current = self.metrics[1] if len(self.metrics) > 1 else self.metrics[0]
        return {
            "seed": self.seed,
            "safe": self.safe,
            "recommended": self.metrics[0].as_json(),
            "current": current.as_json(),
        }


def holdout_summary(holdout: Holdout) -> str:
    """One paragraph on the recommendation out of sample (stderr, ``controller.toml``)."""
    rec = holdout.metrics[0]
    text = (
        f"Out of sample ({rec.episodes} takers of seed {holdout.seed}): drop "
        f"{_pct(rec.drop_rate)}, false release {_pct(rec.false_release_rate)}, kept "
        f"{_pct(rec.kept_rate)}, latency median {_ms(rec.latency_p50_s)} / p95 "
        f"{_ms(rec.latency_p95_s)}."
    )
    if not holdout.safe:
        text += (
            f" NOT SAFE out of sample: {rec.unsafe} unsafe episodes (holdout/failures/c00/);"
            " do not load it before reading them."
        )
    return text


def candidate_metrics(thresholds: Thresholds, results: list[EpisodeResult]) -> CandidateMetrics:
    """The figures of one candidate from its episodes' results."""
    n = len(results)
    released_after_take = [
        r for r in results if r.release_latency_s is not None and not r.false_release
    ]
    latencies = [float(r.release_latency_s or 0.0) for r in released_after_take]
    tugs = [
        float(r.t_released - r.t_take_start)
        for r in released_after_take
        if r.outcome == "released" and r.t_released is not None and r.t_take_start is not None
    ]
    dropped = sum(1 for r in results if r.outcome == "dropped")
    false_releases = sum(1 for r in results if r.false_release)
    kept = sum(1 for r in results if r.kept_wrongly)
    return CandidateMetrics(
        thresholds=thresholds,
        episodes=n,
        drop_rate=_rate(dropped, n),
        false_release_rate=_rate(false_releases, n),
        kept_rate=_rate(kept, n),
        latency_p50_s=_percentile(latencies, 50),
        latency_p95_s=_percentile(latencies, 95),
        tug_p50_s=_percentile(tugs, 50),
        unsafe=sum(1 for r in results if r.outcome == "dropped" or r.false_release),
        kept=kept,
        failures=sum(1 for r in results if r.failed),
        faults=sum(1 for r in results if r.outcome == "fault"),
        dropped=dropped,
        false_releases=false_releases,
    )


def upper95(count: int, n: int) -> float:
    """The one-sided 95 % upper Clopper-Pearson bound on a rate seen ``count`` times in ``n``
    trials: the rate at which ``count`` or fewer would be seen only 5 % of the time
    (``beta.ppf(0.95, count + 1, n - count)``; 1 when every trial or none was seen)."""
    if n <= 0 or count >= n:
        return 1.0
    return float(beta.ppf(0.95, count + 1, n - count))


def _rate(count: int, n: int) -> float:
    return round(count / n, 6) if n else 0.0


def _percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    return round(float(np.percentile(np.asarray(values), q)), 4)


def recommend(metrics: list[CandidateMetrics]) -> int:
    """Index of the recommended candidate (see the module docstring)."""
    return min(range(len(metrics)), key=lambda i: (metrics[i].rank_key(), i))


def pareto_front(metrics: list[CandidateMetrics]) -> list[int]:
    """Indices of the candidates no other beats on every one of (unsafe count, kept count,
    latency p95) while being strictly better on one."""

    def objectives(m: CandidateMetrics) -> tuple[float, float, float]:
        key = m.rank_key()
        return (key[0], key[1], key[2])

    points = [objectives(m) for m in metrics]
    front = []
    for i, p in enumerate(points):
        dominated = any(
            all(q[k] <= p[k] for k in range(3)) and any(q[k] < p[k] for k in range(3))
            for j, q in enumerate(points)
            if j != i
        )
        if not dominated:
            front.append(i)
    return front


def report_markdown(
    metrics: list[CandidateMetrics],
    chosen: int,
    front: list[int],
    population: Population,
    seed: int,
    failure_counts: dict[int, int],
    current: int | None = None,
    holdout: Holdout | None = None,
    falsify_section: list[str] | None = None,
    safe: bool | None = None,
) -> str:
    """``report.md``: what was swept, the table, the choice and why, where the failures are;
    ``current``: the candidate that is the configuration run now (its own section);
    ``holdout``: how the recommendation did on takers of another seed (its own section);
    ``falsify_section``: the falsifier's (its lines); ``safe``: the verdict (None: the
    sweep's alone)."""
    rec = metrics[chosen]
    n = rec.episodes
    if safe is None:
        safe = rec.unsafe == 0 and (holdout is None or holdout.safe)
    verdict = (
        "**Safe** by every check that ran: no drop and no release before a take."
        if safe
        else "**NOT SAFE**: some check that ran (sweep, holdout, falsifier) found an "
        "episode the recommendation dropped or released before the take; read them below."
    )
    lines = [
        "# Release-threshold tuning",
        "",
        verdict,
        "",
        f"{len(metrics)} candidates x {n} sampled takers (population `{population.name}`, "
        f"seed {seed}); the same {n} people for every candidate.",
        "",
        "## Recommendation",
        "",
        f"**{rec.thresholds.label()}** (written to `controller.toml`).",
        "",
        _why(metrics, chosen),
        "",
        f"Over {n} episodes: drop rate {_pct(rec.drop_rate)} (95 % upper bound "
        f"{_pct(rec.drop_rate_upper95, 3)}), false-release rate "
        f"{_pct(rec.false_release_rate)} (bound {_pct(rec.false_release_rate_upper95, 3)}), "
        f"kept rate {_pct(rec.kept_rate)}, release latency "
        f"median {_ms(rec.latency_p50_s)} / p95 {_ms(rec.latency_p95_s)}, tug time median "
        f"{_ms(rec.tug_p50_s)}; {rec.failures} failing episodes ({rec.faults} faults).",
        "",
        *_current_section(metrics, chosen, current),
        *_holdout_section(holdout),
        *(falsify_section or []),
        "## Candidates",
        "",
        "Rates are shares of all episodes; bound: the one-sided 95 % upper Clopper-Pearson "
        "bound. Pareto: no other candidate is at least as good on unsafe releases, kept and "
        "p95 latency and better on one. See `pareto.png`.",
        "",
        "| # | share | pull [N] | dwell [ms] | grace [ms] | lift [N] | fast take [N / ms] "
        "| drop (bound) | false release (bound) | kept | latency p50 / p95 [ms] "
        "| tug p50 [ms] | failures | Pareto |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for i, m in enumerate(metrics):
        t = m.thresholds
        marks = ["recommended" if i == chosen else ("yes" if i in front else "")]
        marks += ["current"] if i == current else []
        mark = ", ".join(word for word in marks if word)
        lines.append(
            f"| c{i:02d} | {t.min_load_share:g} | {t.min_pull_n:g} | {t.dwell_s * 1000:g} "
            f"| {t.grace_s * 1000:g} | {t.min_lift_n:g} "
            f"| {t.fast_rise_n:g} / {t.fast_window_s * 1000:g} "
            f"| {_pct(m.drop_rate)} ({_pct(m.drop_rate_upper95, 3)}) "
            f"| {_pct(m.false_release_rate)} ({_pct(m.false_release_rate_upper95, 3)}) "
            f"| {_pct(m.kept_rate)} | {_ms(m.latency_p50_s, unit=False)} / "
            f"{_ms(m.latency_p95_s, unit=False)} | {_ms(m.tug_p50_s, unit=False)} "
            f"| {m.failures} | {mark} |"
        )
    total = sum(failure_counts.values())
    lines += [
        "",
        "## Failing episodes",
        "",
        f"{total} failing episodes are written as scenario files under `failures/cNN/`, each "
        "folder with the candidate's `controller.toml`. Replay one with",
        "",
        "```",
        "handover demo --scenario failures/cNN/NAME.toml --config failures/cNN/controller.toml",
        "```",
        "",
        "A file's `expect` is what a correct controller does; its header comment says what "
        "the candidate did.",
        "",
    ]
    return "\n".join(lines)


def _current_section(
    metrics: list[CandidateMetrics], chosen: int, current: int | None
) -> list[str]:
    """The configuration run now (``--config``, else the shipped ``controller.toml``)
    against the recommendation."""
    if current is None:
        return []
    cur, rec = metrics[current], metrics[chosen]
    lines = ["## The configuration run now", ""]
    if current == chosen:
        lines.append(f"c{current:02d}, {cur.thresholds.label()}, is the recommendation.")
    else:
        lines.append(
            f"c{current:02d}, {cur.thresholds.label()} (the configuration swept from): drop "
            f"rate {_pct(cur.drop_rate)}, false-release rate {_pct(cur.false_release_rate)}, "
            f"kept rate {_pct(cur.kept_rate)}, release latency median "
            f"{_ms(cur.latency_p50_s)} / p95 {_ms(cur.latency_p95_s)}: {cur.unsafe} unsafe "
            f"episodes against the recommendation's {rec.unsafe}, {cur.kept} kept against "
            f"{rec.kept}."
        )
    return [*lines, ""]


def _holdout_section(holdout: Holdout | None) -> list[str]:
    """The recommendation and the configuration run now on people of another seed."""
    if holdout is None:
        return []
    n = holdout.metrics[0].episodes
    lines = [
        f"## Out of sample: {n} takers of seed {holdout.seed}",
        "",
        "The recommendation was chosen among the candidates on the sweep's takers; on "
        "people it was not chosen on it may do worse (`--holdout-seed`).",
        "",
        "| # | | drop | false release | kept | latency p50 / p95 [ms] | failures |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    names = ["recommended", "current"]
    for k, (i, m) in enumerate(zip(holdout.picks, holdout.metrics, strict=True)):
        name = names[k] if len(holdout.picks) > 1 else "recommended, current"
        lines.append(
            f"| c{i:02d} | {name} | {_pct(m.drop_rate)} | {_pct(m.false_release_rate)} "
            f"| {_pct(m.kept_rate)} | {_ms(m.latency_p50_s, unit=False)} / "
            f"{_ms(m.latency_p95_s, unit=False)} | {m.failures} |"
        )
    lines += ["", holdout_summary(holdout), ""]
    if holdout.failures:
        where = "`holdout/failures/c00/` (the recommendation)"
        if len(holdout.picks) > 1:
            where += " and `holdout/failures/c01/` (the configuration run now)"
        lines += [f"Their failing episodes are under {where}, replayed like the others.", ""]
    return lines


def _why(metrics: list[CandidateMetrics], chosen: int) -> str:
    rec = metrics[chosen]
    safest = [m for m in metrics if m.unsafe == rec.unsafe]
    parts = [
        f"It is among the {len(safest)} of {len(metrics)} candidates with the fewest unsafe "
        f"episodes ({rec.unsafe}: dropped or released before the person took any load)"
    ]
    least_kept = [m for m in safest if m.kept == rec.kept]
    parts.append(
        f"of those, {len(least_kept)} keep the object from the fewest people who took hold "
        f"({rec.kept})"
    )
    parts.append(
        f"and of those it releases fastest at the 95th percentile ({_ms(rec.latency_p95_s)})."
    )
    text = "; ".join(parts[:2]) + " " + parts[2]
    if rec.unsafe or rec.kept:
        text += (
            " No candidate reached zero failures: read the failing episodes before trusting "
            "these thresholds."
        )
    return text


def _pct(rate: float, digits: int = 2) -> str:
    return f"{rate * 100:.{digits}f} %"


def _ms(value_s: float | None, unit: bool = True) -> str:
    if value_s is None:
        return "-"
    return f"{value_s * 1000:.0f}" + (" ms" if unit else "")
