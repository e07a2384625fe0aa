"""The fast take's window and rate: its margin over what grips do, against release latency.

The fast take counts a lift of ``fast_lift_n`` (under the ``min_lift_n`` floor) when it rose
by ``fast_rise_n`` over the last ``fast_window_s``: a take's pace. A firm grip's own wobble
rises too, so the threshold needs a margin over the fastest rise any grip shows before the
person takes anything; every newton per second of margin costs release latency. This prints
both for a grid of windows and rates:

- **margin**: the threshold over the highest rise (over that window) that a grip held for the
  dwell before any take, at a lift of at least ``fast_lift_n``, among the cycles the gate's
  share and push rules count (the same inputs as ``bench_gate_wobble.py``), per seed and
  the worst over the seeds. Under 1 the fast take opens the gripper on someone who took
  nothing. Sampled takers of the shipped population run with the gate shut (the tuner's
  reference episodes, :func:`handover.tune.shared.reference_config`); the rise over each
  window comes from the lift the gate read, restarted where the controller restarts its own
  (:class:`behaviors.gate_trackers.LiftRise`: on entering ``engaged`` and until the grab's
  onset has settled).
- **latency**: the shipped scenarios that expect ``released``, each run as a full episode
  with that window and rate: their release latency median (the target: <= 200 ms) and the
  slowest.

    .venv/bin/python benchmarks/bench_fast_take.py [--seeds 7 8] [--takers N] [--workers K]
        [--windows-ms 30 40 50] [--rates 14 15 16]
"""

from __future__ import annotations

import argparse
import math
import statistics
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np

from behaviors import release_gate
from behaviors.config import ControllerConfig
from behaviors.controller import ControllerOutputs
from handover.episode import EpisodeOptions, load_controller_config, run_episode
from handover.record.cycle import CycleRecord
from handover.tune.population import load_population, sample_scenario
from handover.tune.shared import reference_config
from handover.world.scenario import load_scenario, shipped_scenarios

#: The loop's period [s] (500 Hz).
PERIOD_S = 0.002


def _with_window(config: ControllerConfig, window_s: float) -> ControllerConfig:
    return replace(config, gate=replace(config.gate, fast_window_s=window_s))


def grip_runs(args: tuple[int, int, float]) -> list[np.ndarray]:
    """The lift [N] the gate read before the take of taker ``index`` of ``seed``, in runs
    of consecutive cycles since the controller (re)started its rise (``LiftRise``), with
    NaN where the grab, the share or the push rule does not let the lift count; the
    reference records its own rise over ``min_window_s`` to find those restarts."""
    seed, index, min_window_s = args
    base = load_controller_config(None)
    scenario = sample_scenario(load_population(), index, seed)
    gate_cfg = base.gate
    lag = round(min_window_s / PERIOD_S)  # a restarted rise is NaN for this many cycles
    runs: list[np.ndarray] = []
    lifts: list[float] = []  # the current stretch of consecutive gate cycles
    finite: list[bool] = []  # its recorded rise is a number

    def close() -> None:
        # Split the stretch where the recorded rise turns NaN: the controller restarted its
        # rise there (or the onset had not settled). A run starts `lag` cycles before its
        # first finite rise: the first reading the restarted rise took.
        n = len(lifts)
        start = None
        for i in range(n + 1):
            fin = finite[i] if i < n else False
            if fin and start is None:
                start = max(0, i - lag)
            elif not fin and start is not None:
                runs.append(np.asarray(lifts[start:i]))
                start = None
        lifts.clear()
        finite.clear()

    def observe(record: CycleRecord, outputs: ControllerOutputs) -> bool:
        take = (record.truth or {}).get("take_start_s")
        gate = record.gate
        if gate is None or (take is not None and record.t_s >= take):
            close()
            return bool(outputs.done) or take is not None
        lift, pull, rise = float(gate["lift_n"]), float(gate["pull_n"]), gate["lift_rise_n"]
        counts = (
            gate["grab_held"]
            and gate["load_share"] >= gate_cfg.min_load_share
            and not release_gate.pushed(lift, pull, gate_cfg)
        )
        lifts.append(lift if counts else math.nan)
        finite.append(math.isfinite(rise))
        return bool(outputs.done)

    config = _with_window(reference_config(base, base.gestures.grace_s), min_window_s)
    options = EpisodeOptions(controller=config, write=False, progress=False, observer=observe)
    run_episode(scenario, options)
    close()
    return runs


def worst_rise(runs: list[np.ndarray], window_s: float, lift_n: float, dwell_n: int) -> float:
    """The highest rise [N] over ``window_s`` held for ``dwell_n`` consecutive cycles at a
    lift of at least ``lift_n`` (-inf: none)."""
    k = round(window_s / PERIOD_S)
    best = -math.inf
    for lift in runs:
        if len(lift) <= k + dwell_n - 1:
            continue
        rise = lift[k:] - lift[:-k]
        with np.errstate(invalid="ignore"):
            ok = (lift[k:] >= lift_n) & np.isfinite(rise)
        held = np.lib.stride_tricks.sliding_window_view(np.where(ok, rise, -math.inf), dwell_n)
        best = max(best, float(held.min(axis=1).max()))
    return best


def scenario_latencies(config: ControllerConfig) -> list[float]:
    """Release latency [s] of every shipped scenario that expects ``released``."""
    out = []
    for name in shipped_scenarios():
        scenario = load_scenario(name)
        if scenario.expect != "released":
            continue
        options = EpisodeOptions(controller=config, write=False, progress=False)
        summary = run_episode(scenario, options)
        lat = summary["release_latency_s"]
        out.append(math.inf if lat is None else float(lat))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[7, 8])
    parser.add_argument("--takers", type=int, default=500, help="per seed")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--windows-ms", type=float, nargs="+", default=[30.0, 40.0, 50.0])
    parser.add_argument("--rates", type=float, nargs="+", default=[14.0, 15.0, 15.5, 16.0])
    args = parser.parse_args()
    base = load_controller_config(None)
    g = base.gate
    windows = sorted(w / 1000.0 for w in args.windows_ms)
    dwell_n = round(g.dwell_s / PERIOD_S) + 1  # cycles: held_s >= dwell_s spans dwell_n
    runs: dict[int, list[list[np.ndarray]]] = {}
    with ProcessPoolExecutor(args.workers) as pool:
        for seed in args.seeds:
            tasks = [(seed, i, windows[0]) for i in range(args.takers)]
            runs[seed] = []
            for k, r in enumerate(pool.map(grip_runs, tasks, chunksize=4), 1):
                runs[seed].append(r)
                if k % max(1, args.takers // 5) == 0:
                    print(f"  seed {seed}: {k}/{args.takers} takers", flush=True)
    print(
        f"\n{args.takers} takers per seed; shipped: {g.fast_lift_n} N risen by {g.fast_rise_n} N "
        f"within {g.fast_window_s * 1000:.0f} ms, dwell {g.dwell_s * 1000:.0f} ms, "
        f"lift floor {g.min_lift_n} N"
    )
    for window in windows:
        worst = {}
        for seed in args.seeds:
            values = [worst_rise(r, window, g.fast_lift_n, dwell_n) for r in runs[seed]]
            i = int(np.argmax(values))
            worst[seed] = (values[i], i)
        top = max(v for v, _ in worst.values())
        where = ", ".join(
            f"seed {s} {v:.2f} N (taker {i})" if math.isfinite(v) else f"seed {s} none"
            for s, (v, i) in worst.items()
        )
        print(f"\nwindow {window * 1000:.0f} ms: highest rise held before a take: {where}")
        for rate in args.rates:
            rise = round(rate * window, 3)
            config = replace(base, gate=replace(g, fast_rise_n=rise, fast_window_s=window))
            lat = scenario_latencies(config)
            margin = rise / top if top > 0 else math.inf
            print(
                f"  {rate:5.1f} N/s ({rise:.3f} N): margin {margin:4.2f}  scenarios: median "
                f"{statistics.median(lat) * 1000:4.0f} ms, slowest {max(lat) * 1000:4.0f} ms",
                flush=True,
            )


if __name__ == "__main__":
    main()
