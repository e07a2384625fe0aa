"""The tuner's population on a moving arm: how many takers' episodes pause the transport (or
the retreat) with nobody touching the arm, and how many drop or release early.

Each taker of ``handover tune``'s population (sim_configs/takers.toml, ``--seed``, realistic
errors unless the population says otherwise) runs one full episode with the shipped
controller (sim_configs/controller.toml) and detector. A pause counts as *without contact*
when the simulated person was applying no action (no gesture, no bump) on the cycle the chart
entered ``transport_paused`` or ``retreat_paused``. Printed: pauses with and without
contact, the outcomes (released, dropped, early release, others).

Run: ``.venv/bin/python benchmarks/bench_pauses.py [--takers N] [--seed S] [--workers K]``
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from behaviors.states import ChartState
from handover.episode import EpisodeOptions, run_episode
from handover.tune.population import load_population, sample_scenario

PAUSED = (ChartState.TRANSPORT_PAUSED, ChartState.RETREAT_PAUSED)


def run_taker(args: tuple[int, int]) -> dict[str, Any]:
    """One taker's episode: its outcome and the pauses it entered (with or without contact)."""
    index, seed = args
    scenario = sample_scenario(load_population(), index, seed)
    pauses: list[dict[str, Any]] = []

    def observe(record: Any, outputs: Any) -> bool:
        if record.chart_state in PAUSED:
            truth = record.truth or {}
            actions = truth.get("actions", ())
            pauses.append(
                {"t_s": record.t_s, "state": record.chart_state.value, "actions": actions}
            )
        return False

    summary = run_episode(scenario, EpisodeOptions(write=False, progress=False, observer=observe))
    return {
        "index": index,
        "outcome": summary["outcome"],
        "expected": scenario.expect,
        "pauses": pauses,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--takers", type=int, default=200)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    start = time.perf_counter()
    jobs = [(i, args.seed) for i in range(args.takers)]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run_taker, jobs, chunksize=4))
    outcomes = Counter(r["outcome"] for r in results)
    without = [r for r in results if any(not p["actions"] for p in r["pauses"])]
    with_contact = [r for r in results if any(p["actions"] for p in r["pauses"])]
    print(
        f"{args.takers} takers of seed {args.seed}, {time.strftime('%Y-%m-%d')}, "
        f"{time.perf_counter() - start:.0f} s"
    )
    print(f"episodes pausing with no true contact: {len(without)}")
    for r in without:
        print(f"  taker {r['index']}: {r['pauses']} -> {r['outcome']}")
    print(f"episodes pausing on a true contact: {len(with_contact)}")
    print(f"outcomes: {dict(outcomes)}")
    print(f"not the expected outcome: {sum(r['outcome'] != r['expected'] for r in results)}")


if __name__ == "__main__":
    main()
