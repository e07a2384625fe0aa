"""``handover bench``: what the control cycle costs over the shipped scenarios (the README's
performance figures).

Runs each scenario (all shipped ones by default) ``--repeat`` times, in rounds (every
scenario once per round: the machine's speed drifts over tens of seconds, and a slow spell
should not land on one scenario), with the episode log written, and times every cycle's
stages on the thread's CPU clock (:class:`handover.bench.StageProbe`). Prints a table per
scenario, and with ``--json`` one object (docs/realtime.md#handover-bench explains each key).
``--realtime`` paces every episode to the wall clock and counts its overruns. ``--view`` runs
every episode a second time with the live viewer of ``handover demo --view`` (its own process,
fed at display rate, a websocket client reading all it sends as a browser would), alternating
the order from round to round, and prints both sides: the JSON object's figures are without
the viewer, ``with_view`` holds the same figures with it.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from handover.commands.checks import json_text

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
    parser.add_argument(
        "--view",
        action="store_true",
        help="also run each episode with the live viewer and show both side by side",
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
    from handover.bench import bare_library_us, bench_figures
    from handover.errors import UserError
    from handover.world.scenario import load_scenario, shipped_scenarios

    if args.repeat < 1:
        raise UserError(f"--repeat {args.repeat}: expected at least 1")
    if args.view:
        from handover.view.live import require_viser

        require_viser("bench --view")
    names = args.scenario or shipped_scenarios()
    scenarios = [load_scenario(name) for name in names]  # a bad name fails before any run
    modes = (False, True) if args.view else (False,)
    runs: dict[bool, _Runs] = {mode: _Runs() for mode in modes}
    with tempfile.TemporaryDirectory(prefix="handover-bench-") as tmp:
        for k in range(args.repeat):
            for scenario in scenarios:
                for view in modes if k % 2 == 0 else modes[::-1]:
                    out = Path(tmp) / f"{scenario.name}-{k}{'-view' if view else ''}"
                    runs[view].add(scenario.name, *_run_one(scenario, out, args.realtime, view))
                    if not args.json:
                        outcome = runs[view].summaries[-1]["outcome"]
                        side = " (with the viewer)" if view else ""
                        sys.stderr.write(
                            f"  round {k + 1}/{args.repeat}: {scenario.name}{side}: {outcome}\n"
                        )
    bare = bare_library_us()
    figures = runs[False].figures(bench_figures, bare, args.realtime)
    if args.view:
        figures["with_view"] = runs[True].figures(bench_figures, bare, args.realtime)
    if args.json:
        sys.stdout.write(json_text(figures, indent=2))
    else:
        _print_table(figures, args.realtime)
        if args.view:
            sys.stdout.write("\nwith the live viewer:\n")
            _print_table(figures["with_view"], args.realtime)
            _print_sides(figures)
    passed = all(f["passed"] == f["runs"] for f in (figures, figures.get("with_view", figures)))
    return 0 if passed else 1


class _Runs:
    """One side's runs (with or without the viewer): probes, summaries, by scenario."""

    def __init__(self) -> None:
        self.probes: list[Any] = []
        self.summaries: list[dict[str, Any]] = []
        self.by_scenario: dict[str, list[tuple[dict[str, Any], Any]]] = {}

    def add(self, name: str, summary: dict[str, Any], probe: Any) -> None:
        self.probes.append(probe)
        self.summaries.append(summary)
        self.by_scenario.setdefault(name, []).append((summary, probe))

    def figures(self, bench_figures: Any, bare: Any, realtime: bool) -> dict[str, Any]:
        figures: dict[str, Any] = bench_figures(self.probes, self.summaries, bare, realtime)
        figures["scenarios"] = {
            name: _scenario_row(runs, realtime) for name, runs in self.by_scenario.items()
        }
        if "view_frames" in self.summaries[0]:
            figures["view_frames"] = {
                key: sum(s["view_frames"][key] for s in self.summaries)
                for key in ("sent", "dropped")
            }
        return figures


def _run_one(scenario: Any, out: Path, realtime: bool, view: bool) -> tuple[dict[str, Any], Any]:
    """One episode, timed; with ``view`` fed to a live viewer read by a websocket client."""
    from handover.bench import StageProbe
    from handover.episode import EpisodeOptions, run_episode

    probe, span = StageProbe(), _CpuSpan()
    options = EpisodeOptions(
        out_dir=out, realtime=realtime, progress=False, observer=span, probe=probe
    )
    if view:
        from handover.episode import episode_metadata, load_controller_config
        from handover.view.feed import ViewSetup
        from handover.view.live import LiveViewer

        metadata = episode_metadata(scenario, load_controller_config(None))
        viewer = LiveViewer(ViewSetup.from_metadata(metadata), port=0)
        try:
            viewer.attach_reader()
            summary = run_episode(scenario, dataclasses.replace(options, viewer=viewer.feed))
            summary["view_frames"] = {"sent": viewer.feed.sent, "dropped": viewer.feed.dropped}
        finally:
            viewer.close()
    else:
        summary = run_episode(scenario, options)
    probe.finish()
    summary["rtf_cpu"] = span.rtf()
    return summary, probe


def _print_sides(figures: dict[str, Any]) -> None:
    """The figures the viewer could move, without and with it, side by side."""
    a, b = figures, figures["with_view"]
    out = sys.stdout
    out.write(f"\n{'':24s} {'without --view':>15s} {'with --view':>12s}\n")
    for key in ("p50", "p99", "p999", "max"):
        name = f"CPU per cycle {key} [us]"
        out.write(f"{name:24s} {a['cycle_cpu_us'][key]:15.0f} {b['cycle_cpu_us'][key]:12.0f}\n")
    out.write(f"{'real-time factor (wall)':24s} {a['rtf']:15.1f} {b['rtf']:12.1f}\n")
    out.write(f"{'real-time factor (CPU)':24s} {a['rtf_cpu']:15.1f} {b['rtf_cpu']:12.1f}\n")
    frames = b.get("view_frames", {"sent": 0, "dropped": 0})
    out.write(f"frames sent to the viewer {frames['sent']}, dropped {frames['dropped']}\n")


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
