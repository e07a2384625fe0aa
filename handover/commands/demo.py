"""``handover demo``: one simulated robot-to-human handover, judged against its scenario."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

NAME = "demo"
HELP = "run a simulated handover episode (default: the cooperative scenario)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario",
        default="cooperative",
        metavar="NAME|FILE",
        help="a shipped scenario name (sim_configs/scenarios/NAME.toml) or a scenario file",
    )
    parser.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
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
        "--view",
        action="store_true",
        help="show the episode live in 3D in the browser (viser), then play it back until "
        "Ctrl-C; the episode is the same as without (add --realtime to watch at its pace)",
    )
    parser.add_argument(
        "--view-host", default="127.0.0.1", help="the viewer's address (default 127.0.0.1)"
    )
    parser.add_argument(
        "--view-port", type=int, default=8080, help="the viewer's port (default 8080; 0: any)"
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
    from handover.episode import EpisodeOptions, run_episode
    from handover.errors import UserError
    from handover.world.scenario import load_scenario, with_seed

    if args.backend == "ur":
        if args.view:
            raise UserError("--view shows the simulated arm; not with --backend ur")
        if not args.robot_ip:
            raise UserError("--backend ur needs --robot-ip IP")
        from handover.real_run import run_real

        return run_real(args)
    if args.robot_ip or args.ur_config:
        raise UserError("--robot-ip and --ur-config are only used with --backend ur")
    scenario = with_seed(load_scenario(args.scenario), args.seed)
    options = EpisodeOptions(
        config_path=args.config,
        out_dir=args.out,
        realtime=args.realtime,
        progress=not args.json,
    )
    if not args.view:
        return _report(args, run_episode(scenario, options))
    viewer = _start_viewer(args, scenario)
    try:
        summary = run_episode(scenario, dataclasses.replace(options, viewer=viewer.feed))
        code = _report(args, summary)
        if summary.get("out_dir"):
            viewer.show_log(Path(summary["out_dir"]) / "episode.mcap")
        sys.stderr.write(f"viewer: playing the episode back at {viewer.url} (Ctrl-C to stop)\n")
        sys.stderr.flush()
        try:
            viewer.wait()
        except KeyboardInterrupt:
            pass
        return code
    finally:
        viewer.close()


def _start_viewer(args: argparse.Namespace, scenario: Any) -> Any:
    """The live viewer for ``scenario`` (its handover pose, the gate's thresholds)."""
    from handover.episode import episode_metadata, load_controller_config
    from handover.view.feed import ViewSetup
    from handover.view.live import LiveViewer, check_address

    check_address(args.view_host, args.view_port, "--view-port")
    config = load_controller_config(args.config)
    setup = ViewSetup.from_metadata(episode_metadata(scenario, config))
    viewer = LiveViewer(setup, args.view_host, args.view_port)
    sys.stderr.write(f"viewer: {viewer.url}\n")
    sys.stderr.flush()
    return viewer


def _report(args: argparse.Namespace, summary: dict[str, Any]) -> int:
    """Print the summary (JSON on stdout, or the verdict line); the exit code."""
    if args.json:
        sys.stdout.write(json.dumps(summary, indent=2) + "\n")
        sys.stdout.flush()
    else:
        verdict = "PASS" if summary["passed"] else "FAIL"
        latency = summary.get("release_latency_s")
        lat = f", release latency {latency * 1000:.0f} ms" if isinstance(latency, float) else ""
        sys.stderr.write(
            f"{verdict}: {summary['scenario']}: outcome {summary['outcome']} "
            f"(expected {summary['expected']}){lat}; summary in {summary['out_dir']}\n"
        )
    return 0 if summary["passed"] else 1
