"""How much lift a grip makes before anyone takes anything: the margin under ``min_lift_n``.

Runs sampled takers of the shipped population with the shipped controller whose gate can
never open (the tuner's reference episodes, :func:`handover.tune.shared.reference_config`),
and for every taker who holds a grab before taking (or never takes) reads what the gate
read in that time: the highest lift held for the dwell time (the minimum over each
``dwell_s`` window, the maximum over the windows), among the cycles the push rule lets
count (:func:`behaviors.release_gate.pushed`: a push towards the robot of ``max_push_n`` and
of ``max_push_per_lift`` of the lift stops it) and, separately, the cycles it stops (a touch
from below that the detector named a grab). The release gate opens an object nobody has
taken when the first figure reaches ``min_lift_n`` (with the share) or a pull reaches
``min_pull_n``: the percentiles say how much margin the shipped thresholds keep over the
grips' own wobble. The fast take (a lift of ``fast_lift_n`` that rose by ``fast_rise_n`` within
``fast_window_s``) gets two figures, each held for the dwell among the counted cycles: the
highest rise while the lift is at least ``fast_lift_n`` (its margin under ``fast_rise_n``)
and the highest lift while the rise is at least ``fast_rise_n`` (under ``fast_lift_n``).

    .venv/bin/python benchmarks/bench_gate_wobble.py [--takers N] [--seed S] [--workers K]
"""

from __future__ import annotations

import argparse
import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from behaviors import release_gate
from behaviors.controller import ControllerOutputs
from handover.episode import EpisodeOptions, load_controller_config, run_episode
from handover.record.cycle import CycleRecord
from handover.tune.population import load_population, sample_scenario
from handover.tune.shared import reference_config
from handover.world.sim_params import load_sim_params


def _windowed_max_of_min(values: list[float], n: int) -> float:
    """The highest value held for ``n`` consecutive entries (NaN: shorter than ``n``)."""
    if len(values) < n:
        return math.nan
    windows = np.lib.stride_tricks.sliding_window_view(np.asarray(values), n)
    return float(windows.min(axis=1).max())


def one_taker(args: tuple[int, int]) -> tuple[float, float, float, float, float, float]:
    """(counted lift, lift while pushed, pull, fast rise, fast lift, mass [kg]) before the
    take of taker ``index``."""
    seed, index = args
    base = load_controller_config(None)
    scenario = sample_scenario(load_population(), index, seed)
    period_s = load_sim_params(overrides=scenario.sensor).arm.period_s
    dwell_n = max(1, round(base.gate.dwell_s / period_s))  # cycles
    lifts: list[list[float]] = [[]]
    pushed: list[list[float]] = [[]]
    pulls: list[list[float]] = [[]]
    fast_rises: list[list[float]] = [[]]  # the rise where the lift reaches fast_lift_n
    fast_lifts: list[list[float]] = [[]]  # the lift where the rise reaches fast_rise_n

    def cut(runs: list[list[float]]) -> None:
        if runs[-1]:
            runs.append([])  # a break: no window spans it

    def observe(record: CycleRecord, outputs: ControllerOutputs) -> bool:
        take = (record.truth or {}).get("take_start_s")
        gate = record.gate
        if gate is None or not gate["grab_held"] or (take is not None and record.t_s >= take):
            for runs in (lifts, pushed, pulls, fast_rises, fast_lifts):
                cut(runs)
            return bool(outputs.done)
        pull = float(gate["pull_n"])
        pulls[-1].append(pull)
        lift, rise = float(gate["lift_n"]), float(gate["lift_rise_n"])
        if not release_gate.pushed(lift, pull, base.gate):
            lifts[-1].append(lift)
            cut(pushed)
            # NaN (no rise yet) and the masked cycles hold nothing: -inf breaks no window.
            ok_lift, ok_rise = lift >= base.gate.fast_lift_n, rise >= base.gate.fast_rise_n
            fast_rises[-1].append(rise if ok_lift and math.isfinite(rise) else -math.inf)
            fast_lifts[-1].append(lift if ok_rise else -math.inf)
        else:
            pushed[-1].append(lift)
            for runs in (lifts, fast_rises, fast_lifts):
                cut(runs)
        return bool(outputs.done)

    config = reference_config(base, base.gestures.grace_s)
    options = EpisodeOptions(controller=config, write=False, progress=False, observer=observe)
    run_episode(scenario, options)

    def worst(runs: list[list[float]]) -> float:
        found = [_windowed_max_of_min(r, dwell_n) for r in runs]
        found = [v for v in found if math.isfinite(v)]
        return max(found) if found else math.nan

    return (
        worst(lifts),
        worst(pushed),
        worst(pulls),
        worst(fast_rises),
        worst(fast_lifts),
        scenario.payload.mass_kg,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--takers", type=int, default=300)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    base = load_controller_config(None)
    rows = []
    with ProcessPoolExecutor(args.workers) as pool:
        tasks = [(args.seed, i) for i in range(args.takers)]
        for k, row in enumerate(pool.map(one_taker, tasks, chunksize=4), 1):
            rows.append(row)
            if k % max(1, args.takers // 10) == 0:
                print(f"  {k}/{args.takers} takers", flush=True)
    data = np.array(rows)
    g = base.gate
    print(
        f"\n{args.takers} takers of seed {args.seed}; shipped gate: lift {g.min_lift_n} N, "
        f"pull {g.min_pull_n} N, push < max({g.max_push_n} N, {g.max_push_per_lift} x lift), "
        f"dwell {g.dwell_s * 1000:.0f} ms, "
        f"onset window {g.onset_window_s * 1000:.0f} ms; fast take: {g.fast_lift_n} N risen by "
        f"{g.fast_rise_n} N within {g.fast_window_s * 1000:.0f} ms"
    )
    names = (
        "lift the gate counts [N]",
        "lift while pushed [N]",
        "pull [N]",
        f"rise, lift >= {g.fast_lift_n} N",
        f"lift, rise >= {g.fast_rise_n} N",
    )
    for col, name in enumerate(names):
        v = data[:, col][np.isfinite(data[:, col])]
        if not len(v):
            print(f"{name:26s} no taker")
            continue
        p50, p99 = np.percentile(v, [50, 99])
        print(f"{name:26s} {len(v):4d} takers  p50 {p50:5.2f}  p99 {p99:5.2f}  max {v.max():5.2f}")
    lift = data[:, 0]
    over = np.flatnonzero(np.isfinite(lift) & (lift >= 0.75 * g.min_lift_n))
    for i in over[np.argsort(-lift[over])]:
        print(f"  taker {i}: {lift[i]:.2f} N held {g.dwell_s * 1000:.0f} ms, {data[i, 5]:.3f} kg")


if __name__ == "__main__":
    main()
