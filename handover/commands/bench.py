"""``handover bench``: what the control cycle costs over the shipped scenarios (the README's
performance figures).

Runs each scenario (all shipped ones by default) ``--repeat`` times, in rounds (every
scenario once per round: the machine's speed drifts over tens of seconds, and a slow spell
should not land on one scenario), with the episode log written, and times every cycle's
stages on the thread's CPU clock (:class:`handover.bench.StageProbe`). Prints a table per
scenario, and with ``--json`` one object (docs/realtime.md#handover-bench explains each key).
``--realtime`` paces every episode to the wall clock and counts its overruns.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

NAME = "bench"
HELP = "time the control cycle over the shipped scenarios (CPU per cycle, stage, library call)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario",
        action="append",
        default=None,
        metavar="NAME|FILE",
        help="a scenario to run (repeatable; default: every shipped scenario)",
    )
    parser.add_argument("--repeat", type=int, default=3, help="runs per scenario (default 3)")
    parser.add_argument(
        "--realtime", action="store_true", help="pace to the wall clock and count overruns"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


class _CpuSpan:
    """An episode observer noting the episode time and the process CPU time of its cycles."""

    def __init__(self) -> None:
        self.first: tuple[float, float] | None = None
        self.last = (0.0, 0.0)

    def __call__(self, record: Any, outputs: Any) -> bool:
        now = (record.t_s, time.process_time())
        if self.first is None:
            self.first = now
        self.last = now
        return False  # never stops the episode

    def rtf(self) -> float:
        if self.first is None:
            return float("nan")
        return (self.last[0] - self.first[0]) / max(self.last[1] - self.first[1], 1e-9)


def run(args: argparse.Namespace) -> int:
    from handover.bench import StageProbe, bare_library_us, bench_figures
    from handover.episode import EpisodeOptions, run_episode
    from handover.errors import UserError
    from handover.world.scenario import load_scenario, shipped_scenarios

    if args.repeat < 1:
        raise UserError(f"--repeat {args.repeat}: expected at least 1")
    names = args.scenario or shipped_scenarios()
    scenarios = [load_scenario(name) for name in names]  # a bad name fails before any run
    probes: list[StageProbe] = []
    summaries: list[dict[str, Any]] = []
    by_scenario: dict[str, list[tuple[dict[str, Any], StageProbe]]] = {}
    with tempfile.TemporaryDirectory(prefix="handover-bench-") as tmp:
        for k in range(args.repeat):
            for scenario in scenarios:
                probe, span = StageProbe(), _CpuSpan()
                options = EpisodeOptions(
                    out_dir=Path(tmp) / f"{scenario.name}-{k}",
                    realtime=args.realtime,
                    progress=False,
                    observer=span,
                    probe=probe,
                )
                summary = run_episode(scenario, options)
                probe.finish()
                summary["rtf_cpu"] = span.rtf()
                probes.append(probe)
                summaries.append(summary)
                by_scenario.setdefault(scenario.name, []).append((summary, probe))
                if not args.json:
                    sys.stderr.write(
                        f"  round {k + 1}/{args.repeat}: {scenario.name}: {summary['outcome']}\n"
                    )
    figures = bench_figures(probes, summaries, bare_library_us(), args.realtime)
    figures["scenarios"] = {
        name: _scenario_row(runs, args.realtime) for name, runs in by_scenario.items()
    }
    if args.json:
        sys.stdout.write(json.dumps(figures, indent=2) + "\n")
    else:
        _print_table(figures, args.realtime)
    return 0 if figures["passed"] == figures["runs"] else 1


def _scenario_row(runs: list[tuple[dict[str, Any], Any]], realtime: bool) -> dict[str, Any]:
    import numpy as np

    totals = np.concatenate(
        [np.array([sum(c.stages_ns) for c in p.cycles], dtype=float) / 1000.0 for _, p in runs]
    )
    first = runs[0][0]
    row: dict[str, Any] = {
        "outcome": first["outcome"],
        "expected": first["expected"],
        "passed": sum(bool(s["passed"]) for s, _ in runs),
        "release_latency_s": first["release_latency_s"],
        "cycle_cpu_us": {
            "p50": round(float(np.percentile(totals, 50)), 1),
            "p99": round(float(np.percentile(totals, 99)), 1),
            "max": round(float(totals.max()), 1),
        },
        "rtf": round(statistics.median(s["rtf"] for s, _ in runs), 2),
    }
    if realtime:
        row["overruns"] = sum(int(s.get("clock", {}).get("overruns", 0)) for s, _ in runs)
    return row


def _print_table(figures: dict[str, Any], realtime: bool) -> None:
    out = sys.stdout
    head = f"{'scenario':18s} {'outcome':9s} {'passed':>6s} {'p50 us':>7s} {'p99 us':>7s}"
    head += f" {'max us':>7s} {'rtf':>6s}" + (f" {'overruns':>8s}" if realtime else "")
    out.write(head + "\n")
    for name, row in figures["scenarios"].items():
        c = row["cycle_cpu_us"]
        line = f"{name:18s} {row['outcome']:9s} {row['passed']:>6d} {c['p50']:7.0f}"
        line += f" {c['p99']:7.0f} {c['max']:7.0f} {row['rtf']:6.1f}"
        if realtime:
            line += f" {row['overruns']:8d}"
        out.write(line + "\n")
    c = figures["cycle_cpu_us"]
    out.write(
        f"\n{figures['runs']} runs, {figures['passed']} as expected; {figures['cycles']} cycles: "
        f"CPU per cycle p50 {c['p50']:.0f} us, p99 {c['p99']:.0f}, p99.9 {c['p999']:.0f}, "
        f"max {c['max']:.0f}\n"
    )
    worst = max(figures["transitions_cpu_us"].items(), key=lambda kv: kv[1], default=None)
    if worst is not None:
        out.write(f"longest state-entry cycle: {worst[1]:.0f} us (entering {worst[0]})\n")
    stages = ", ".join(
        f"{k} {v['mean']:.0f}/{v['max']:.0f}" for k, v in figures["stages_cpu_us"].items()
    )
    out.write(f"stages, mean/max us: {stages}\n")
    bare = ", ".join(f"{k} {v:.1f}" for k, v in figures["bare_cpu_us"].items())
    out.write(f"library calls alone, mean us: {bare}; ratio {figures['ratio']}\n")
    out.write(
        f"real-time factor {figures['rtf']:.1f}x (wall, log written), {figures['rtf_cpu']:.1f}x "
        f"(process CPU); network window {figures['cnn_infer_us']:.0f} us; load average "
        f"{' '.join(str(v) for v in figures['load_average'])}\n"
    )
    if realtime:
        out.write(f"overruns: {figures['overruns']}\n")
