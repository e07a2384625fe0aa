"""Presentation episodes against episodes from home: the same takers, the same candidates.

The tuner runs each sampled taker from the presentation by default
(handover.tune.presentation) and from home with ``--from-home``. This runs both sweeps over
the same N takers of seed 7 with the default 32 candidates (two worker processes) and
prints, per candidate, the drop, false-release and kept rates and the release latency's
median and p95 each way, how many takers' outcomes differ, and the wall time of each
sweep with the load average beside it. Usage: ``python benchmarks/bench_tune_start.py [N]``.
"""

from __future__ import annotations

import os
import sys
import time

from handover.episode import load_controller_config
from handover.tune.population import load_population
from handover.tune.report import candidate_metrics
from handover.tune.sweep import SearchGrid, SweepJob, by_candidate, run_local

SEED = 7


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 100
    population = load_population()
    base = load_controller_config(None)
    candidates = tuple(SearchGrid().candidates(base))
    runs = {}
    for name, from_home in (("presentation", False), ("home", True)):
        job = SweepJob(population, base, candidates, n, SEED, from_home=from_home)
        start = time.perf_counter()
        runs[name] = run_local(job, 2)
        print(
            f"{name}: {n} takers in {time.perf_counter() - start:.0f} s wall "
            f"(load {os.getloadavg()[0]:.1f})",
            flush=True,
        )
    k = len(candidates)
    pres = [
        candidate_metrics(candidates[c], rs)
        for c, rs in enumerate(by_candidate(runs["presentation"], k))
    ]
    home = [
        candidate_metrics(candidates[c], rs) for c, rs in enumerate(by_candidate(runs["home"], k))
    ]

    def ms(v: float | None) -> str:
        return "-" if v is None else f"{v * 1000:.0f}"

    print("| # | drop (pres / home) | false release | kept | latency p50 | latency p95 |")
    print("| --- | --- | --- | --- | --- | --- |")
    for c in range(k):
        a, b = pres[c], home[c]
        print(
            f"| c{c:02d} | {a.drop_rate:.2%} / {b.drop_rate:.2%} | {a.false_release_rate:.2%} / "
            f"{b.false_release_rate:.2%} | {a.kept_rate:.2%} / {b.kept_rate:.2%} | "
            f"{ms(a.latency_p50_s)} / {ms(b.latency_p50_s)} | "
            f"{ms(a.latency_p95_s)} / {ms(b.latency_p95_s)} |"
        )
    differ = sum(
        1 for a, b in zip(runs["presentation"], runs["home"], strict=True) if a.outcome != b.outcome
    )
    print(f"outcomes that differ: {differ} of {len(runs['home'])} (candidate, taker) pairs")


if __name__ == "__main__":
    main()
