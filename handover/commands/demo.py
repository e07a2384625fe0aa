"""``handover demo``: one simulated robot-to-human handover, judged against its scenario."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from handover.commands.checks import json_text, seed

NAME = "demo"
HELP = "run a simulated handover episode (default: the cooperative scenario)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario",
        default="cooperative",
        metavar="NAME|FILE",
        help="a shipped scenario name (sim_configs/scenarios/NAME.toml) or a scenario file",
    )
    parser.add_argument("--seed", type=seed, default=None, help="override the scenario's seed")
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        help="controller configuration TOML (default: sim_configs/controller.toml)",
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="output folder (default: runs/<time>-<scenario>)"
    )
    parser.add_argument(
        "--json", action="store_true", help="print the summary as one JSON object on stdout"
    )
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="pace the simulation to the wall clock (results unchanged)",
    )
    parser.add_argument(
        "--backend",
        choices=("sim", "ur"),
        default="sim",
        help="sim (default) or a real UR5e via ur-rtde",
    )
    parser.add_argument(
        "--robot-ip", default=None, help="the UR5e's IP address (with --backend ur)"
    )
    parser.add_argument(
        "--ur-config",
        type=Path,
        default=None,
        help="TOML with a [ur] table (servoJ gains, gripper kind; with --backend ur)",
    )


def run(args: argparse.Namespace) -> int:
    from handover.commands.checks import out_folder
    from handover.episode import EpisodeOptions, run_episode
    from handover.errors import UserError
    from handover.world.scenario import load_scenario, with_seed

    if args.backend == "ur":
        if not args.robot_ip:
            raise UserError("--backend ur needs --robot-ip IP")
        from handover.real_run import run_real

        return run_real(args)
    if args.robot_ip or args.ur_config:
        raise UserError("--robot-ip and --ur-config are only used with --backend ur")
    scenario = with_seed(load_scenario(args.scenario), args.seed)
    out_folder(args.out)  # before the episode: nothing runs that cannot write its log
    options = EpisodeOptions(
        config_path=args.config,
        out_dir=args.out,
        realtime=args.realtime,
        progress=not args.json,
    )
    summary = run_episode(scenario, options)
    if args.json:
        sys.stdout.write(json_text(summary, indent=2))
    else:
        verdict = "PASS" if summary["passed"] else "FAIL"
        latency = summary.get("release_latency_s")
        lat = f", release latency {latency * 1000:.0f} ms" if isinstance(latency, float) else ""
        sys.stderr.write(
            f"{verdict}: {summary['scenario']}: outcome {summary['outcome']} "
            f"(expected {summary['expected']}){lat}; summary in {summary['out_dir']}\n"
        )
    return 0 if summary["passed"] else 1
