"""``handover replay``: re-run detector, chart and gate offline on a recorded episode."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from handover.commands.checks import json_text

NAME = "replay"
HELP = "re-run the detector, state chart and release gate on a recorded episode.mcap"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, metavar="LOG.mcap", help="an episode written by demo")
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        help="controller TOML to try (default: the recorded one)",
    )
    parser.add_argument(
        "--from",
        dest="source",
        choices=("raw", "contact"),
        default="raw",
        help="compensate the raw wrench again (default) or use the recorded contact wrench",
    )
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    from handover.replay import replay_episode

    summary = replay_episode(args.log, args.config, args.source)
    if summary["log_end"] is not None:
        sys.stderr.write(f"handover replay: note: {args.log}: {summary['log_end']}\n")
    if args.json:
        sys.stdout.write(json_text(summary, indent=2))
        return 0
    rec = summary["recorded"]
    for s in summary["states"]:
        sys.stdout.write(f"{s['t']:8.3f} s  {s['state']}\n")
    latency = summary["release_latency_s"]
    lat = f", release latency {latency * 1e3:.0f} ms" if isinstance(latency, float) else ""
    recorded = (
        f"outcome {rec.get('outcome')}, release at {rec.get('t_release_cmd')} s"
        if rec.get("outcome") is not None
        else "no summary (the log was cut short)"
    )
    sys.stdout.write(
        f"replayed ({summary['source']}): outcome {summary['outcome']}{lat}; recorded: "
        f"{recorded}; {'same' if summary['same_decisions'] else 'different'} decisions\n"
    )
    return 0
