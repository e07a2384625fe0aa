"""Figures of the handover demo over every shipped scenario (the README's demo figures).

Prints, per scenario, the outcome against its expectation, the release latency (release
command minus the ground-truth take start), the controller's per-cycle compute (p50, p99,
max; the simulator's step excluded) and the real-time factor of the whole episode
(simulator + controller + recorder when --record) by the wall clock, and by this process's
CPU time over the episode's cycles (robust when other jobs share the cores; the recorder's
writer process, on the other core, is not in it); then the medians over scenarios.
Wall-clock figures depend on the machine's load: compare ratios within one run.

    .venv/bin/python benchmarks/bench_demo.py [--record] [--repeat N]

With ``--repeat N`` the scenarios run in N rounds (every scenario once per round) and each
figure is the scenario's median over the rounds.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from behaviors.controller import ControllerOutputs
from handover.episode import EpisodeOptions, run_episode
from handover.record.cycle import CycleRecord
from handover.world.scenario import load_scenario, shipped_scenarios


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--record", action="store_true", help="write MCAP + PNG (whole demo)")
    parser.add_argument("--repeat", type=int, default=1, help="runs per scenario (median)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    latencies: list[float] = []
    p99s: list[float] = []
    cpu_p99s: list[float] = []
    rtfs: list[float] = []
    cpu_rtfs: list[float] = []
    passed = 0
    names = shipped_scenarios()
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in names}
    cpu_rtf_runs: dict[str, list[float]] = {name: [] for name in names}
    with tempfile.TemporaryDirectory() as tmp:
        # Rounds over every scenario, not each scenario's repeats in a row: the machine's
        # speed drifts over tens of seconds, and a slow spell should not land on one scenario.
        for k in range(args.repeat):
            for name in names:
                out = Path(tmp) / f"{name}-{k}"
                options = EpisodeOptions(out_dir=out, write=args.record, progress=False)
                clock = _CpuClock()
                options = dataclasses.replace(options, observer=clock)
                runs[name].append(run_episode(load_scenario(name), options))
                cpu_rtf_runs[name].append(clock.rtf())
            if args.repeat > 1:
                round_rtf = statistics.median(runs[n][-1]["rtf"] for n in names)
                print(f"  round {k + 1}: median real-time factor {round_rtf:.1f}x", flush=True)
    print(
        f"{'scenario':18s} {'outcome':9s} {'expect':9s} {'latency':>8s} "
        f"{'p50 us':>7s} {'p99 us':>7s} {'max us':>8s} {'rtf':>6s} {'cpu rtf':>7s}"
    )
    for name in names:
        s = runs[name][0]
        rtf = statistics.median(r["rtf"] for r in runs[name])
        cpu_rtf = statistics.median(cpu_rtf_runs[name])
        cpu_rtfs.append(cpu_rtf)
        p99 = statistics.median(r["cycle_time_us"]["p99"] for r in runs[name])
        passed += s["passed"]
        lat = s["release_latency_s"]
        if s["expected"] == "released" and lat is not None:
            latencies.append(lat)
        p99s.append(p99)
        cpu_p99s.append(statistics.median(r["cycle_cpu_us"]["p99"] for r in runs[name]))
        rtfs.append(rtf)
        lat_txt = f"{lat * 1e3:6.0f}ms" if lat is not None else "     -  "
        c = s["cycle_time_us"]
        print(
            f"{name:18s} {s['outcome']:9s} {s['expected']:9s} {lat_txt:>8s} "
            f"{c['p50']:7.0f} {p99:7.0f} {c['max']:8.0f} {rtf:6.1f} {cpu_rtf:7.1f}"
        )
    print(f"\npassed {passed}/{len(names)}")
    if latencies:
        print(
            f"release latency median {statistics.median(latencies) * 1e3:.0f} ms "
            f"(max {max(latencies) * 1e3:.0f} ms) over {len(latencies)} released scenarios"
        )
    print(
        f"per-cycle compute p99: median {statistics.median(p99s):.0f} us, worst {max(p99s):.0f} us"
        f" (wall clock); median {statistics.median(cpu_p99s):.0f} us, worst "
        f"{max(cpu_p99s):.0f} us (thread CPU clock: preemption by other jobs excluded)"
    )
    print(
        f"real-time factor: median {statistics.median(rtfs):.1f}x, slowest {min(rtfs):.1f}x"
        f" ({'with' if args.record else 'without'} recording)"
    )
    print(
        f"real-time factor by this process's CPU time over the cycles: median "
        f"{statistics.median(cpu_rtfs):.1f}x, slowest {min(cpu_rtfs):.1f}x"
    )


class _CpuClock:
    """An episode observer noting the episode time and the process CPU time of every cycle."""

    def __init__(self) -> None:
        self.first: tuple[float, float] | None = None
        self.last: tuple[float, float] = (0.0, 0.0)

    def __call__(self, record: CycleRecord, outputs: ControllerOutputs) -> bool:
        del outputs
        now = (record.t_s, time.process_time())
        if self.first is None:
            self.first = now
        self.last = now
        return False  # never stops the episode

    def rtf(self) -> float:
        assert self.first is not None
        return (self.last[0] - self.first[0]) / max(self.last[1] - self.first[1], 1e-9)


if __name__ == "__main__":
    main()
