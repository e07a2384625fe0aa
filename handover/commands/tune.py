"""``handover tune``: sweep the release gate's thresholds over a population of simulated takers.

Runs N sampled people per candidate setting of (min_load_share, min_pull_n, dwell_s,
grace_s) in parallel worker processes (or on a Ray cluster), then reports per candidate the
drop, false-release and kept rates, the release latency and the tug time, plots the Pareto
front, writes the recommended thresholds as a controller configuration, every failing
episode as a replayable scenario file, and a short report (docs/tuning.md). With
``--holdout-seed`` the recommendation is then run over takers of another seed, people it
was not chosen on, and the report says how it does there.

This module parses and checks the arguments and prints the result; the run itself is
:func:`handover.tune.run.run_tuning`.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from handover.commands.checks import json_text, seed

if TYPE_CHECKING:
    from handover.tune.run import TuningResult

NAME = "tune"
#: Episodes the falsifier runs without --budget (about 9 minutes on two quiet cores).
DEFAULT_BUDGET = 2400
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
        "--seed", type=seed, default=0, metavar="S", help="sampling seed (default %(default)s)"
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
        "--from-home",
        action="store_true",
        help="run the takers' episodes from home (acquire, transport) as the demo does, "
        "instead of from the presentation (about twice the time)",
    )
    parser.add_argument(
        "--falsify",
        action="store_true",
        help="after the sweep, search adaptively within the population's ranges for takers "
        "the recommendation (and the configuration run now) drop an object for",
    )
    parser.add_argument(
        "--budget",
        type=int,
        default=None,
        metavar="N",
        help=f"episodes the falsifier may run (default {DEFAULT_BUDGET})",
    )
    parser.add_argument(
        "--strict",
        action="store_true",
        help="exit with 1 when the recommendation is NOT SAFE (the sweep, the holdout or the "
        "falsifier found an unsafe episode)",
    )
    parser.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="run on a Ray cluster (auto, ray://host:port, local); needs the 'ray' extra",
    )


#: The most sampled people per candidate (32 candidates: 3.2 million episodes).
MAX_EPISODES = 100_000


def max_local_workers() -> int:
    """The most worker processes ``--workers`` may ask for without Ray: 4 per core."""
    return 4 * (os.cpu_count() or 1)


def run(args: argparse.Namespace) -> int:
    from handover.errors import UserError

    if args.ray is not None:
        from handover.tune.ray_backend import require_ray

        require_ray()  # fail in one line before any work
    if not 1 <= args.episodes <= MAX_EPISODES:
        raise UserError(f"--episodes must be 1..{MAX_EPISODES} (got {args.episodes})")
    if args.seed < 0:
        raise UserError(f"--seed must be >= 0 (got {args.seed})")
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers must be >= 1 (got {args.workers})")
    most = max_local_workers()
    if args.ray is None and args.workers is not None and args.workers > most:
        raise UserError(
            f"--workers {args.workers}: at most {most} on this machine (4 per core: each worker "
            "holds its own simulator and models)"
        )
    if args.holdout_seed is not None and args.holdout_seed < 0:
        raise UserError(f"--holdout-seed must be >= 0 (got {args.holdout_seed})")
    if args.budget is not None and not args.falsify:
        raise UserError("--budget is the falsifier's: it needs --falsify")
    if args.budget is not None and args.budget < 1:
        raise UserError(f"--budget must be >= 1 (got {args.budget})")
    if args.holdout_seed == args.seed:
        raise UserError(
            f"--holdout-seed must differ from --seed (both {args.seed}): the same people "
            "would only repeat the sweep"
        )

    from handover.commands.checks import out_folder
    from handover.tune.run import TuningRequest, run_tuning

    out_dir: Path = args.out or Path("runs") / f"tune-{args.seed}"
    out_folder(out_dir)
    request = TuningRequest(
        out_dir=out_dir,
        episodes=args.episodes,
        seed=args.seed,
        population_path=args.population,
        config_path=args.config,
        grid_path=args.grid,
        holdout_seed=args.holdout_seed,
        exact=args.exact,
        workers=args.workers,
        ray_address=args.ray,
        from_home=args.from_home,
        falsify_budget=(args.budget or DEFAULT_BUDGET) if args.falsify else None,
    )
    result = run_tuning(request)
    if args.json:
        sys.stdout.write(json_text(result.as_json()))
    else:
        _print_summary(result)
    if not result.safe:
        sys.stderr.write(
            f"tune: NOT SAFE: the recommendation c{result.chosen:02d} dropped an object or "
            f"released before a take (see {result.request.out_dir}/report.md)\n"
        )
        if args.strict:
            return 1
    return 0


def _print_summary(result: TuningResult) -> None:
    """The recommendation and the configuration run now, and where the files are (stderr)."""
    from handover.tune.report import holdout_summary

    for name, i in (("recommended", result.chosen), ("current", result.current)):
        r = result.metrics[i]
        sys.stderr.write(
            f"{name} c{i:02d}: {r.thresholds.label()}\n"
            f"  drop {r.drop_rate:.2%}  false release {r.false_release_rate:.2%}  "
            f"kept {r.kept_rate:.2%}  latency p50 {_ms(r.latency_p50_s)} "
            f"p95 {_ms(r.latency_p95_s)}  tug p50 {_ms(r.tug_p50_s)}\n"
        )
    if result.holdout is not None:
        sys.stderr.write(holdout_summary(result.holdout) + "\n")
    if result.falsified is not None:
        sys.stderr.write(result.falsified.summary(result.chosen) + "\n")
    sys.stderr.write(
        f"  {result.request.out_dir}/controller.toml, report.md, pareto.png, "
        f"{sum(result.failures.values())} failing episodes in failures/\n"
    )


def _ms(value_s: float | None) -> str:
    return "-" if value_s is None else f"{value_s * 1000:.0f} ms"
