"""Sensor faults while a person only grabs: does the gripper ever open? (the release gate's
fault matrix, docs/chart.md "sensor steps").

The person grabs the presented object (8 N per side, 4 s) and never takes it; meanwhile the
wrist sensor misbehaves once: every fault kind of the scenario schema, several magnitudes and
durations, at several times (in transport; in present before, during and after the grab), on
a light and a heavier object, two seeds. The right outcome is ``kept`` (or ``fault``): the
gripper never opens. Prints the episodes that opened it, then the count per fault kind.

    .venv/bin/python benchmarks/bench_faults.py [--workers K] [--config FILE]
"""

from __future__ import annotations

import argparse
import collections
import itertools
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from behaviors.states import ChartState
from handover.episode import EpisodeOptions, load_controller_config, run_episode
from handover.world.scenario import FaultSpec, grab_only_scenario

#: (kind, magnitudes [N], durations [s]) during the grab (present, 1.6 s), two masses, seed 5.
DURING = [
    ("nan", [0.0], [0.01, 0.05]),
    ("stale", [0.0], [0.01, 0.05, 1.0]),
    ("saturate", [0.0], [0.002, 0.05]),
    ("spike", [-30.0, -5.0, 5.0, 30.0], [0.002, 0.05]),
    ("bias_jump", [-5.0, -2.0, 2.0, 5.0], [0.1, 10.0]),
    ("dropout", [0.0], [0.004, 0.015, 0.05]),
]
#: Spikes and bias jumps at other times, small ones too, on 0.15 and 1 kg, seeds 5 and 6.
WHEN = [("present", 0.3), ("present", 1.6), ("present", 2.5), ("transport", 1.0)]


#: The fields of one case.
FIELDS = ("kind", "magnitude", "duration_s", "mass", "phase", "at_s", "seed")


def cases() -> list[dict[str, Any]]:
    rows: list[tuple[object, ...]] = []
    for kind, magnitudes, durations in DURING:
        for magnitude, duration, mass in itertools.product(magnitudes, durations, (0.3, 1.5)):
            rows.append((kind, magnitude, duration, mass, "present", 1.6, 5))
    for (phase, at_s), kind, magnitude, duration, mass, seed in itertools.product(
        WHEN, ("bias_jump", "spike"), (-5.0, -1.0, 1.0, 5.0), (0.05, 30.0), (0.15, 1.0), (5, 6)
    ):
        if not (kind == "spike" and duration > 1.0):
            rows.append((kind, magnitude, duration, mass, phase, at_s, seed))
    return [dict(zip(FIELDS, row, strict=True)) for row in rows]


def run_case(case: dict[str, Any], config_path: str | None) -> tuple[dict, str, bool]:
    fault = FaultSpec(
        at_s=case["at_s"],
        kind=case["kind"],
        phase=case["phase"],
        duration_s=case["duration_s"],
        magnitude=case["magnitude"],
    )
    scenario = grab_only_scenario(fault, case["mass"], case["seed"])
    config = load_controller_config(Path(config_path) if config_path else None)
    options = EpisodeOptions(controller=config, write=False, progress=False)
    summary = run_episode(scenario, options)
    opened = any(s["state"] == ChartState.RELEASING for s in summary["states"])
    return case, summary["outcome"], opened


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2, help="worker processes")
    parser.add_argument("--config", default=None, help="controller.toml (default: shipped)")
    args = parser.parse_args()
    todo = cases()
    per_kind: collections.Counter[str] = collections.Counter()
    opened_kind: collections.Counter[str] = collections.Counter()
    outcomes: collections.Counter[str] = collections.Counter()
    with ProcessPoolExecutor(args.workers) as pool:
        jobs = [pool.submit(run_case, c, args.config) for c in todo]
        for done, job in enumerate(jobs, 1):
            case, outcome, opened = job.result()
            per_kind[str(case["kind"])] += 1
            outcomes[outcome] += 1
            if opened:
                opened_kind[str(case["kind"])] += 1
                print(f"OPENED: {case} -> {outcome}", flush=True)
            if done % 20 == 0:
                print(f"  {done}/{len(todo)} episodes", flush=True)
    print(f"\n{'fault kind':10s} {'episodes':>8s} {'opened':>6s}")
    for kind, n in sorted(per_kind.items()):
        print(f"{kind:10s} {n:8d} {opened_kind[kind]:6d}")
    total = sum(opened_kind.values())
    print(
        f"\ngripper opened in {total} of {len(todo)} grab-only episodes; outcomes {dict(outcomes)}"
    )


if __name__ == "__main__":
    main()
