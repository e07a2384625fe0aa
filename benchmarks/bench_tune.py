"""How fast ``handover tune`` runs: episodes per second per worker, and what a full sweep costs.

Samples takers of the shipped population and runs, in this process:

1. ``--exact``'s way: one full episode per (candidate, person) pair, with the shipped
   thresholds (every candidate's episode costs about the same) -- CPU time per episode;
2. the default way: :func:`handover.tune.shared.run_person` for the default candidates (32) --
   CPU time per person, i.e. per one episode of each candidate, and how each result was found;

then the default way through the sweep's worker pool, and projects the wall time of 2,000
episodes per candidate for the default grid on this machine's cores.
Usage: ``python benchmarks/bench_tune.py [N]``.
"""

from __future__ import annotations

import collections
import statistics
import sys
import time

import torch

from handover.episode import EpisodeOptions, load_controller_config, run_episode
from handover.tune.population import load_population, sample_scenario
from handover.tune.shared import run_person
from handover.tune.sweep import SearchGrid, SweepJob, default_workers, run_local

SEED = 2026
PEOPLE = 2000


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 8
    torch.set_num_threads(1)
    population = load_population()
    base = load_controller_config(None)
    candidates = tuple(SearchGrid().candidates())
    k = len(candidates)
    workers = default_workers()
    print(f"sampled takers: {n} (population {population.name!r}, seed {SEED}); {k} candidates")

    episode_cpu_s, sim_s = [], []
    for index in range(n):
        scenario = sample_scenario(population, index, SEED)
        start = time.process_time()
        summary = run_episode(
            scenario, EpisodeOptions(controller=base, write=False, progress=False)
        )
        episode_cpu_s.append(time.process_time() - start)
        sim_s.append(float(summary["duration_s"]))
    per_episode = statistics.median(episode_cpu_s)
    before = 1.0 / per_episode
    print(
        f"before (--exact, one full episode per pair): CPU per episode median "
        f"{per_episode:.2f} s (simulated {statistics.median(sim_s):.1f} s) = "
        f"{before:.3f} episodes/s/worker"
    )

    job = SweepJob(population, base, candidates, n, SEED)
    person_cpu_s = []
    sources: collections.Counter[str] = collections.Counter()
    for index in range(n):
        start = time.process_time()
        results = run_person(job, index)
        person_cpu_s.append(time.process_time() - start)
        sources.update(r.source for r in results)
    per_person = statistics.fmean(person_cpu_s)
    after = k / per_person
    print(
        f"after (shared references): CPU per taker, all {k} candidates: mean {per_person:.2f} s "
        f"(median {statistics.median(person_cpu_s):.2f}, max {max(person_cpu_s):.2f}) = "
        f"{after:.2f} episodes/s/worker, {after / before:.1f}x"
    )
    found = ", ".join(f"{name} {count}" for name, count in sorted(sources.items()))
    print(f"  how the {n * k} results were found: {found}")

    start = time.perf_counter()
    run_local(job, workers)
    wall = time.perf_counter() - start
    pool_rate = n * k / wall
    print(
        f"worker pool: {workers} workers, {n} takers x {k} candidates in {wall:.1f} s wall = "
        f"{pool_rate:.2f} episodes/s (incl. worker start-up; shared machine)"
    )

    total = PEOPLE * k
    print(
        f"projected, {PEOPLE:,} takers x {k} candidates on {workers} workers: "
        f"before {total / (before * workers) / 3600:.1f} h; "
        f"after {total / (after * workers) / 60:.1f} min at the CPU rate, "
        f"{total / pool_rate / 60:.1f} min at the measured pool rate"
    )


if __name__ == "__main__":
    main()
