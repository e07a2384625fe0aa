"""One tuning run: the sweep over the candidates, the holdout, and the files it leaves.

:func:`run_tuning` is what ``handover tune`` does once its arguments are checked: it sweeps
every candidate setting of the release gate over the sampled takers (worker processes, or a
Ray cluster), picks the recommendation, optionally runs it (and the configuration run now)
over takers of another seed, and writes the recommended ``controller.toml``, the failing
episodes as replayable scenario files, ``pareto.png`` and ``report.md`` into the output
folder. With ``falsify`` it then searches for takers the recommendation (and the
configuration run now) fail (handover.tune.falsify). The recommendation is **safe** only when
the sweep, the holdout and the falsifier (those that ran) found no unsafe episode; otherwise
the written ``controller.toml`` opens with a NOT SAFE header. It returns a
:class:`TuningResult`; printing it is the command's.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from behaviors.config import ControllerConfig
from handover.episode import load_controller_config
from handover.tune.artifacts import config_toml, plot_pareto, write_failures
from handover.tune.falsify import CandidateFindings
from handover.tune.population import Population, load_population
from handover.tune.report import (
    CandidateMetrics,
    Holdout,
    candidate_metrics,
    holdout_summary,
    pareto_front,
    recommend,
    report_markdown,
)
from handover.tune.sweep import (
    EpisodeResult,
    ProgressBar,
    SearchGrid,
    SweepJob,
    Thresholds,
    by_candidate,
    default_workers,
    load_grid,
    run_local,
    with_current,
)


@dataclass(frozen=True, kw_only=True)
class TuningRequest:
    """What to tune over: the files (None: the shipped ones), the takers and where to run.

    ``episodes`` sampled takers of ``seed`` per candidate; ``holdout_seed``: run the
    recommendation over as many takers of that seed afterwards; ``exact``: every (candidate,
    taker) pair its own episode; ``workers`` local processes (None: all cores) unless
    ``ray_address`` names a Ray cluster.
    """

    out_dir: Path
    episodes: int
    seed: int
    population_path: Path | None = None
    config_path: Path | None = None
    grid_path: Path | None = None
    holdout_seed: int | None = None
    exact: bool = False
    workers: int | None = None
    ray_address: str | None = None
    from_home: bool = False
    falsify_budget: int | None = None  # --falsify: episodes the search may run


@dataclass(frozen=True)
class TuningResult:
    """The sweep's metrics per candidate, the recommendation (``chosen``) and the
    configuration run now (``current``) as indices into them, the holdout if one ran, and the
    failing episodes written per candidate."""

    request: TuningRequest
    metrics: list[CandidateMetrics]
    chosen: int
    current: int
    holdout: Holdout | None
    failures: dict[int, int]
    falsified: Falsified | None = None
    elapsed_s: float = 0.0  # wall time of the whole run [s]

    @property
    def recommended(self) -> CandidateMetrics:
        return self.metrics[self.chosen]

    @property
    def safe(self) -> bool:
        """No unsafe episode for the recommendation in the sweep, the holdout or the
        falsifier's search (those that ran)."""
        return verdict_safe(self.recommended, self.holdout, self.falsified, self.chosen)

    def as_json(self) -> dict[str, Any]:
        """The object ``handover tune --json`` prints."""
        payload: dict[str, Any] = {
            "candidates": [m.as_json() for m in self.metrics],
            "recommended": {**self.recommended.as_json(), "safe": self.safe},
            "current": self.metrics[self.current].as_json(),
            "episodes": self.request.episodes,
            "elapsed_s": round(self.elapsed_s, 1),
        }
        if self.holdout is not None:
            payload["holdout"] = self.holdout.as_json()
        if self.falsified is not None:
            payload["falsify"] = self.falsified.as_json()
        return payload


def verdict_safe(
    recommended: CandidateMetrics,
    holdout: Holdout | None,
    falsified: Falsified | None,
    chosen: int,
) -> bool:
    """The recommendation is safe when nothing that ran found an unsafe episode for it."""
    if recommended.unsafe:
        return False
    if holdout is not None and not holdout.safe:
        return False
    return falsified is None or falsified.unsafe_of(chosen) == 0


def _write_stderr(line: str) -> None:
    sys.stderr.write(line + "\n")


def run_tuning(request: TuningRequest, note: Callable[[str], None] = _write_stderr) -> TuningResult:
    """Sweep, choose, hold out and write the files of ``request``; ``note`` receives a line
    before each sweep saying what runs where (a progress bar follows on stderr)."""
    start = time.perf_counter()
    population = load_population(request.population_path)
    base = load_controller_config(request.config_path)
    grid = load_grid(request.grid_path, base) if request.grid_path else SearchGrid()
    candidates, current = with_current(grid.candidates(base), base)
    job = SweepJob(
        population,
        base,
        candidates,
        request.episodes,
        request.seed,
        exact=request.exact,
        from_home=request.from_home,
    )
    out_dir = request.out_dir
    out_dir.mkdir(parents=True, exist_ok=True)

    workers = request.workers or default_workers()
    units = len(job.units())
    where = (
        f"Ray at {request.ray_address}"
        if request.ray_address
        else f"{min(workers, units)} worker processes"
    )
    how = "each its own episode" if request.exact else "sharing reference episodes per taker"
    how += ", from home" if request.from_home else ", from the presentation"
    note(
        f"tune: {len(candidates)} candidates x {request.episodes} takers = "
        f"{len(job.tasks())} episodes ({how}) on {where}"
    )

    def sweep(sweep_job: SweepJob) -> tuple[list[CandidateMetrics], list[EpisodeResult]]:
        progress = ProgressBar(len(sweep_job.tasks()))
        if request.ray_address is not None:
            from handover.tune.ray_backend import run_ray

            results = run_ray(request.ray_address, sweep_job, progress)
        else:
            results = run_local(sweep_job, workers, progress)
        n = len(sweep_job.candidates)
        metrics = [
            candidate_metrics(sweep_job.candidates[c], rs)
            for c, rs in enumerate(by_candidate(results, n))
        ]
        return metrics, results

    metrics, results = sweep(job)
    chosen = recommend(metrics)
    front = pareto_front(metrics)
    recommended = metrics[chosen]
    holdout: Holdout | None = None
    if request.holdout_seed is not None:
        # The recommendation, and the configuration run now, on people they were not
        # chosen on: a threshold picked among many on one sample is fitted to its rarest
        # grips (docs/tuning.md: seed 7's pick dropped 0.1 % of seed 9's takers).
        picks = [chosen] if current == chosen else [chosen, current]
        hold_job = SweepJob(
            population,
            base,
            tuple(candidates[i] for i in picks),
            request.episodes,
            request.holdout_seed,
            exact=request.exact,
            from_home=request.from_home,
        )
        note(
            f"tune: holdout, {len(picks)} candidates x {request.episodes} takers of seed "
            f"{request.holdout_seed}"
        )
        hold_metrics, hold_results = sweep(hold_job)
        hold_failures = write_failures(out_dir / "holdout", hold_job, hold_metrics, hold_results)
        holdout = Holdout(request.holdout_seed, hold_metrics, picks, hold_failures)
    falsified: Falsified | None = None
    if request.falsify_budget is not None:
        falsified = _falsify(request, population, base, candidates, chosen, current, note)
    safe = verdict_safe(recommended, holdout, falsified, chosen)
    header = ""
    if not safe:
        header = not_safe_header(recommended, holdout, falsified, chosen) + "\n#\n"
    header += (
        f"Recommended by handover tune: {recommended.thresholds.label()}\n"
        f"({request.episodes} takers of population {population.name!r}, seed {request.seed}; "
        "see report.md). Load with: handover demo --config THIS_FILE"
    )
    if holdout is not None:
        header += "\n" + holdout_summary(holdout)
    if falsified is not None:
        header += "\n" + falsified.summary(chosen)
    (out_dir / "controller.toml").write_text(
        config_toml(recommended.thresholds.apply(base), header)
    )
    failures = write_failures(out_dir, job, metrics, results)
    plot_pareto(metrics, front, chosen, out_dir / "pareto.png", current)
    (out_dir / "report.md").write_text(
        report_markdown(
            metrics,
            chosen,
            front,
            population,
            request.seed,
            failures,
            current,
            holdout,
            falsified.report_section() if falsified is not None else None,
            safe,
        )
    )
    return TuningResult(
        request,
        metrics,
        chosen,
        current,
        holdout,
        failures,
        falsified,
        time.perf_counter() - start,
    )


def not_safe_header(
    recommended: CandidateMetrics,
    holdout: Holdout | None,
    falsified: Falsified | None,
    chosen: int,
) -> str:
    """The loud first lines of a ``controller.toml`` whose recommendation is not safe."""
    why = []
    if recommended.unsafe:
        why.append(f"{recommended.unsafe} unsafe episodes in the sweep (failures/)")
    if holdout is not None and not holdout.safe:
        why.append(f"{holdout.metrics[0].unsafe} in the holdout (holdout/failures/)")
    if falsified is not None and falsified.unsafe_of(chosen):
        why.append(
            f"{falsified.unsafe_of(chosen)} unsafe takers found by the falsifier "
            f"(falsify/{falsified.name_of(chosen)}/)"
        )
    return (
        "!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!\n"
        "NOT SAFE: these thresholds dropped an object or released before a take:\n"
        + "; ".join(why)
        + ".\nDo not load this file on a robot before reading those episodes.\n"
        "!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!"
    )


@dataclass(frozen=True)
class Falsified:
    """The falsifier's search: its budget and seed, the candidates it searched (sweep
    indices) and what it found for each, and the unsafe files written per candidate."""

    budget: int
    seed: int
    picks: list[int]
    found: list[CandidateFindings]
    written: dict[int, int]

    def name_of(self, candidate: int) -> str:
        return f"c{candidate:02d}"

    def unsafe_of(self, candidate: int) -> int:
        """Unsafe takers found for sweep candidate ``candidate`` (0 if not searched)."""
        if candidate not in self.picks:
            return 0
        return len(self.found[self.picks.index(candidate)].unsafe)

    def as_json(self) -> dict[str, Any]:
        return {
            "budget": self.budget,
            "seed": self.seed,
            "candidates": {
                self.name_of(i): f.as_json() for i, f in zip(self.picks, self.found, strict=True)
            },
        }

    def summary(self, chosen: int) -> str:
        """One line on what the search found for the recommendation."""
        f = self.found[self.picks.index(chosen)]
        worst = f.worst.results[0].scenario if f.worst is not None else "-"
        text = (
            f"Falsifier ({self.budget} episodes, seed {self.seed}): worst margin "
            f"{f.worst_margin:.3f} ({worst})"
        )
        if f.unsafe:
            text += f"; NOT SAFE: {len(f.unsafe)} unsafe takers (falsify/{self.name_of(chosen)}/)"
        return text + "."

    def report_section(self) -> list[str]:
        """report.md's section on the search."""
        lines = [
            f"## The falsifier: {self.budget} episodes, seed {self.seed}",
            "",
            "An adaptive search (cross-entropy method) within the population's ranges for "
            "takers the candidate drops an object for or releases before they take it, "
            "guided by each episode's margin (1 minus how close the gate came to opening "
            "before the take, held for the dwell; at most 0: unsafe).",
            "",
            "| # | episodes | worst margin | worst taker | unsafe found |",
            "| --- | --- | --- | --- | --- |",
        ]
        for i, f in zip(self.picks, self.found, strict=True):
            worst = f.worst.results[0].scenario if f.worst is not None else "-"
            lines.append(
                f"| {self.name_of(i)} | {f.evaluated} | {f.worst_margin:.3f} | {worst} "
                f"| {len(f.unsafe)} |"
            )
        lines += [
            "",
            "The unsafe takers and each candidate's worst are scenario files under "
            "`falsify/cNN/` beside the candidate's `controller.toml`.",
            "",
        ]
        return lines


def _falsify(
    request: TuningRequest,
    population: Population,
    base: ControllerConfig,
    candidates: tuple[Thresholds, ...],
    chosen: int,
    current: int,
    note: Callable[[str], None],
) -> Falsified:
    """The falsifier over the recommendation and the configuration run now."""
    from handover.tune.falsify import FalsifyJob, run_falsifier, write_findings

    assert request.falsify_budget is not None
    picks = [chosen] if current == chosen else [chosen, current]
    job = FalsifyJob(population, base, tuple(candidates[i] for i in picks), request.seed)
    workers = request.workers or default_workers()
    note(
        f"tune: falsifier, {len(picks)} candidates, {request.falsify_budget} episodes "
        f"(seed {request.seed}) on {workers} worker processes"
    )
    found = run_falsifier(job, request.falsify_budget, workers, ProgressBar(request.falsify_budget))
    names = [f"c{i:02d}" for i in picks]
    written = write_findings(request.out_dir, job, names, found)
    return Falsified(request.falsify_budget, request.seed, picks, found, written)
