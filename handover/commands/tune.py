"""``handover tune``: sweep the release gate's thresholds over a population of simulated takers.

Runs N sampled people per candidate setting of (min_load_share, min_pull_n, dwell_s,
grace_s) in parallel worker processes (or on a Ray cluster), then reports per candidate the
drop, false-release and kept rates, the release latency and the tug time, plots the Pareto
front, writes the recommended thresholds as a controller configuration, every failing
episode as a replayable scenario file, and a short report (docs/tuning.md). With
``--holdout-seed`` the recommendation is then run over takers of another seed, people it
was not chosen on, and the report says how it does there.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

NAME = "tune"
HELP = "tune the release thresholds over a population of simulated takers"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--population",
        type=Path,
        default=None,
        metavar="FILE",
        help="taker population TOML (default: sim_configs/takers.toml)",
    )
    parser.add_argument(
        "--episodes",
        type=int,
        default=200,
        metavar="N",
        help="sampled people per candidate (default %(default)s)",
    )
    parser.add_argument(
        "--workers", type=int, default=None, metavar="K", help="worker processes (all cores)"
    )
    parser.add_argument(
        "--seed", type=int, default=0, metavar="S", help="sampling seed (default %(default)s)"
    )
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help="the controller configuration the candidates change and whose own thresholds are "
        "measured as 'current' (default: sim_configs/controller.toml)",
    )
    parser.add_argument(
        "--grid",
        type=Path,
        default=None,
        metavar="FILE",
        help="candidate values TOML (keys min_load_share, min_pull_n, dwell_s, grace_s, "
        "min_lift_n: "
        "arrays); default: the built-in 2x2x2x2x2 grid (32 candidates); the --config's own "
        "thresholds join as one more candidate when not in the grid",
    )
    parser.add_argument(
        "--holdout-seed",
        type=int,
        default=None,
        metavar="S",
        help="after the sweep, run the recommendation (and the configuration run now) over "
        "as many takers of this other seed, people it was not chosen on, and report "
        "how it does there (twice the takers' time)",
    )
    parser.add_argument(
        "--json", action="store_true", help="print the results as one JSON object on stdout"
    )
    parser.add_argument(
        "--out", type=Path, default=None, metavar="DIR", help="output folder (default runs/tune-S)"
    )
    parser.add_argument(
        "--exact",
        action="store_true",
        help="run every (candidate, taker) pair as its own full episode instead of sharing "
        "reference episodes between candidates (same results, ~15x slower; a cross-check)",
    )
    parser.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="run on a Ray cluster (auto, ray://host:port, local); needs the 'ray' extra",
    )


def run(args: argparse.Namespace) -> int:
    from handover.errors import UserError

    if args.ray is not None:
        from handover.tune.ray_backend import require_ray

        require_ray()  # fail in one line before any work
    if args.episodes < 1:
        raise UserError(f"--episodes must be >= 1 (got {args.episodes})")
    if args.seed < 0:
        raise UserError(f"--seed must be >= 0 (got {args.seed})")
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers must be >= 1 (got {args.workers})")
    if args.holdout_seed is not None and args.holdout_seed < 0:
        raise UserError(f"--holdout-seed must be >= 0 (got {args.holdout_seed})")
    if args.holdout_seed == args.seed:
        raise UserError(
            f"--holdout-seed must differ from --seed (both {args.seed}): the same people "
            "would only repeat the sweep"
        )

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

    population = load_population(args.population)
    base = load_controller_config(args.config)
    grid = load_grid(args.grid, base) if args.grid else SearchGrid()
    candidates, current = with_current(grid.candidates(), base)
    job = SweepJob(population, base, candidates, args.episodes, args.seed, exact=args.exact)
    out_dir: Path = args.out or Path("runs") / f"tune-{args.seed}"
    out_dir.mkdir(parents=True, exist_ok=True)

    total = len(job.tasks())
    workers = args.workers or default_workers()
    units = len(job.units())
    where = f"Ray at {args.ray}" if args.ray else f"{min(workers, units)} worker processes"
    how = "each its own episode" if args.exact else "sharing reference episodes per taker"
    sys.stderr.write(
        f"tune: {len(candidates)} candidates x {args.episodes} takers = {total} episodes "
        f"({how}) on {where}\n"
    )

    def sweep(sweep_job: SweepJob) -> tuple[list[CandidateMetrics], list[EpisodeResult]]:
        progress = ProgressBar(len(sweep_job.tasks()))
        if args.ray is not None:
            from handover.tune.ray_backend import run_ray

            results = run_ray(args.ray, sweep_job, progress)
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
    if args.holdout_seed is not None:
        # The recommendation, and the configuration run now, on people they were not
        # chosen on: a threshold picked among many on one sample is fitted to its rarest
        # grips (docs/tuning.md, "Session 12": seed 7's pick dropped 0.1 % of seed 9's).
        picks = [chosen] if current == chosen else [chosen, current]
        hold_job = SweepJob(
            population,
            base,
            tuple(candidates[i] for i in picks),
            args.episodes,
            args.holdout_seed,
            exact=args.exact,
        )
        sys.stderr.write(
            f"tune: holdout, {len(picks)} candidates x {args.episodes} takers of seed "
            f"{args.holdout_seed}\n"
        )
        hold_metrics, hold_results = sweep(hold_job)
        hold_failures = write_failures(
            out_dir / "holdout", population, args.holdout_seed, hold_metrics, base, hold_results
        )
        holdout = Holdout(args.holdout_seed, hold_metrics, picks, hold_failures)
    header = (
        f"Recommended by handover tune: {recommended.thresholds.label()}\n"
        f"({args.episodes} takers of population {population.name!r}, seed {args.seed}; "
        "see report.md). Load with: handover demo --config THIS_FILE"
    )
    if holdout is not None:
        header += "\n" + holdout_summary(holdout)
    (out_dir / "controller.toml").write_text(
        config_toml(recommended.thresholds.apply(base), header)
    )
    failures = write_failures(out_dir, population, args.seed, metrics, base, results)
    plot_pareto(metrics, front, chosen, out_dir / "pareto.png", current)
    (out_dir / "report.md").write_text(
        report_markdown(metrics, chosen, front, population, args.seed, failures, current, holdout)
    )
    payload: dict[str, object] = {
        "candidates": [m.as_json() for m in metrics],
        "recommended": recommended.as_json(),
        "current": metrics[current].as_json(),
        "episodes": args.episodes,
    }
    if holdout is not None:
        payload["holdout"] = holdout.as_json()
    if args.json:
        sys.stdout.write(json.dumps(payload) + "\n")
    else:
        for name, i in (("recommended", chosen), ("current", current)):
            r = metrics[i]
            sys.stderr.write(
                f"{name} c{i:02d}: {r.thresholds.label()}\n"
                f"  drop {r.drop_rate:.2%}  false release {r.false_release_rate:.2%}  "
                f"kept {r.kept_rate:.2%}  latency p50 {_ms(r.latency_p50_s)} "
                f"p95 {_ms(r.latency_p95_s)}  tug p50 {_ms(r.tug_p50_s)}\n"
            )
        if holdout is not None:
            sys.stderr.write(holdout_summary(holdout) + "\n")
        sys.stderr.write(
            f"  {out_dir}/controller.toml, report.md, pareto.png, "
            f"{sum(failures.values())} failing episodes in failures/\n"
        )
    return 0


def _ms(value_s: float | None) -> str:
    return "-" if value_s is None else f"{value_s * 1000:.0f} ms"
