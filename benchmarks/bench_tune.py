"""How fast ``handover tune`` runs: CPU per taker from home and from the presentation, and
what sweeps of 2,000 and 10,000 takers cost.

Samples takers of the shipped population (seed 7) and runs, in this process, for the default
32 candidates: :func:`handover.tune.shared.run_person` on each taker's episode from home
(``--from-home``) and on its presentation episode (the default), measuring CPU time
(``os.times``, the process and the forked references it reaped: the figure a loaded
machine changes least), then the default way
through the sweep's two-worker pool (wall time, on whatever else the machine runs). Projects
the wall time of 2,000 and 10,000 takers on two cores at this run's CPU per taker (a loaded
machine inflates it: on a quiet one a taker from home costs about 0.67 s), and prints the
load average beside it. Usage: ``python benchmarks/bench_tune.py [N] [--runs R]
[--presentation-only]`` (``--runs``: the presentation episodes measured R times, their
median projected; ``--presentation-only``: neither from home nor the pool).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch

from handover.episode import load_controller_config
from handover.tune.population import load_population
from handover.tune.shared import run_person
from handover.tune.sweep import SearchGrid, SweepJob, run_local

SEED = 7
WORKERS = 2


def cpu_s() -> float:
    """This process's CPU seconds and its reaped children's (the forked references)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def cpu_per_taker(job: SweepJob) -> list[float]:
    """CPU seconds of each taker's references (and any full episode) for every candidate."""
    out = []
    for index in range(job.episodes):
        start = cpu_s()
        run_person(job, index)
        out.append(cpu_s() - start)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("takers", nargs="?", type=int, default=20)
    parser.add_argument(
        "--runs", type=int, default=1, help="measure the presentation episodes this many times"
    )
    parser.add_argument(
        "--presentation-only", action="store_true", help="skip from home and the worker pool"
    )
    args = parser.parse_args()
    n = args.takers
    torch.set_num_threads(1)
    population = load_population()
    base = load_controller_config(None)
    candidates = tuple(SearchGrid().candidates(base))
    print(f"{n} takers of seed {SEED}, {len(candidates)} candidates; load {os.getloadavg()}")
    run_person(SweepJob(population, base, candidates, 1, SEED), 0)  # warm the caches
    per = {}
    starts = [("from the presentation", False)] * args.runs
    if not args.presentation_only:
        starts = [("from home", True), *starts]
    runs: list[float] = []
    for name, from_home in starts:
        job = SweepJob(population, base, candidates, n, SEED, from_home=from_home)
        cpu = cpu_per_taker(job)
        per[name] = statistics.fmean(cpu)
        if not from_home:
            runs.append(per[name])
        print(
            f"{name}: CPU per taker mean {per[name]:.3f} s (median "
            f"{statistics.median(cpu):.3f}, max {max(cpu):.3f}); load {os.getloadavg()[0]:.1f}",
            flush=True,
        )
    per["from the presentation"] = statistics.median(runs)
    if len(runs) > 1:
        print(f"from the presentation, median of {len(runs)} runs: {statistics.median(runs):.3f} s")
    if "from home" in per:
        ratio = per["from home"] / per["from the presentation"]
        print(f"presentation episodes: {ratio:.2f}x less CPU per taker")
    if not args.presentation_only:
        job = SweepJob(population, base, candidates, n, SEED)
        start = time.perf_counter()
        run_local(job, WORKERS)
        wall = time.perf_counter() - start
        print(
            f"worker pool: {WORKERS} workers, {n} takers in {wall:.1f} s wall "
            f"({wall / n:.3f} s per taker; load {os.getloadavg()})"
        )
    for people in (2000, 10000):
        for name, per_taker in per.items():
            print(
                f"projected, {people:,} takers on {WORKERS} cores at this CPU per taker, {name}: "
                f"{people * per_taker / WORKERS / 60:.1f} min"
            )


if __name__ == "__main__":
    main()
