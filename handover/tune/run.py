"""One tuning run: the sweep over the candidates, the holdout, and the files it leaves.

:func:`run_tuning` is what ``handover tune`` does once its arguments are checked: it sweeps
every candidate setting of the release gate over the sampled takers (worker processes, or a
Ray cluster), picks the recommendation, optionally runs it (and the configuration run now)
over takers of another seed, and writes the recommended ``controller.toml``, the failing
episodes as replayable scenario files, ``pareto.png`` and ``report.md`` into the output
folder. It returns a :class:`TuningResult`; printing it is the command's.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from handover.episode import load_controller_config
from handover.tune.artifacts import config_toml, plot_pareto, write_failures
from handover.tune.population import load_population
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

    @property
    def recommended(self) -> CandidateMetrics:
        return self.metrics[self.chosen]

    def as_json(self) -> dict[str, Any]:
        """The object ``handover tune --json`` prints."""
        payload: dict[str, Any] = {
            "candidates": [m.as_json() for m in self.metrics],
            "recommended": self.recommended.as_json(),
            "current": self.metrics[self.current].as_json(),
            "episodes": self.request.episodes,
        }
        if self.holdout is not None:
            payload["holdout"] = self.holdout.as_json()
        return payload


def _write_stderr(line: str) -> None:
    sys.stderr.write(line + "\n")


def run_tuning(request: TuningRequest, note: Callable[[str], None] = _write_stderr) -> TuningResult:
    """Sweep, choose, hold out and write the files of ``request``; ``note`` receives a line
    before each sweep saying what runs where (a progress bar follows on stderr)."""
    population = load_population(request.population_path)
    base = load_controller_config(request.config_path)
    grid = load_grid(request.grid_path, base) if request.grid_path else SearchGrid()
    candidates, current = with_current(grid.candidates(), base)
    job = SweepJob(
        population, base, candidates, request.episodes, request.seed, exact=request.exact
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
        )
        note(
            f"tune: holdout, {len(picks)} candidates x {request.episodes} takers of seed "
            f"{request.holdout_seed}"
        )
        hold_metrics, hold_results = sweep(hold_job)
        hold_failures = write_failures(
            out_dir / "holdout", population, request.holdout_seed, hold_metrics, base, hold_results
        )
        holdout = Holdout(request.holdout_seed, hold_metrics, picks, hold_failures)
    header = (
        f"Recommended by handover tune: {recommended.thresholds.label()}\n"
        f"({request.episodes} takers of population {population.name!r}, seed {request.seed}; "
        "see report.md). Load with: handover demo --config THIS_FILE"
    )
    if holdout is not None:
        header += "\n" + holdout_summary(holdout)
    (out_dir / "controller.toml").write_text(
        config_toml(recommended.thresholds.apply(base), header)
    )
    failures = write_failures(out_dir, population, request.seed, metrics, base, results)
    plot_pareto(metrics, front, chosen, out_dir / "pareto.png", current)
    (out_dir / "report.md").write_text(
        report_markdown(
            metrics, chosen, front, population, request.seed, failures, current, holdout
        )
    )
    return TuningResult(request, metrics, chosen, current, holdout, failures)
