"""``handover demo --backend ur``: the same loop on a real UR5e through ur-rtde.

NOT TESTED AGAINST A ROBOT (none is reachable where this project is built). What differs
from the simulation: the backend is :class:`robot.ur_rtde.UrRtdeBackend`, paced by an
absolute-deadline clock that counts overruns (an overrun is reported to the controller,
whose safety rules stop the arm and keep the object); there is no simulated person and no
ground truth, so the outcome is the controller's own (``released`` once its verify step saw
the load leave the sensor). The object is picked where the arm stands at start (home), and
presented at the scenario's ``[handover]`` pose, so the same scenario files serve.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from handover.clock import ClockStats, DeadlineClock
from handover.config import from_mapping, load_toml
from handover.drive import drive
from handover.episode import build_loop, load_controller_config
from handover.episode_files import finish_outputs, make_out_dir, open_recorder
from handover.episode_tracker import EpisodeTracker
from handover.errors import ConfigError, UserError
from handover.loop import rotation_from_rpy
from handover.progress import Progress
from handover.world.scenario import load_scenario
from robot.errors import BackendError
from robot.model import ROBOTIQ_2F85, UR5eModel
from robot.ur_rtde import UrRtdeBackend, UrRtdeConfig


class _BackendPaced:
    """The loop clock when the backend's ``sync()`` already waits on the deadline clock."""

    def __init__(self, clock: DeadlineClock) -> None:
        self._clock = clock

    @property
    def period_s(self) -> float:
        return self._clock.period_s

    @property
    def t_s(self) -> float:
        return self._clock.t_s

    @property
    def overruns(self) -> int:
        return self._clock.overruns

    def wait(self) -> float:
        return 0.0

    def stats(self) -> ClockStats:
        return self._clock.stats()


def load_ur_config(path: Path | None, robot_ip: str) -> UrRtdeConfig:
    """The ``[ur]`` table of ``path`` (defaults without one), with ``robot_ip`` from the flag."""
    data: dict[str, object] = {}
    if path is not None:
        table = load_toml(path).get("ur", {})
        if not isinstance(table, dict):
            raise ConfigError(str(path), "ur", "expected a table")
        data = dict(table)
    data["robot_ip"] = robot_ip
    return from_mapping(UrRtdeConfig, data, source=str(path or "--robot-ip"), prefix="ur")


def run_real(args: argparse.Namespace) -> int:
    """Run one handover on the UR5e at ``args.robot_ip``; return the CLI exit code."""
    scenario = load_scenario(args.scenario)
    config = load_controller_config(args.config)
    ur = load_ur_config(args.ur_config, args.robot_ip)
    clock = DeadlineClock(ur.period_s)
    model = UR5eModel(tool=ROBOTIQ_2F85)
    try:
        connected = UrRtdeBackend(ur, pacer=clock)
    except BackendError as exc:  # no robot at that address: the user's argument
        raise UserError(str(exc)) from exc
    out_dir = make_out_dir(args.out, f"ur-{scenario.name}")  # only once connected
    lost: str | None = None
    with connected as backend:
        q0 = np.asarray(backend.read().q_rad)
        home = tuple(float(v) for v in model.flange_pose(q0).translation)
        loop = build_loop(
            backend,
            model,
            config,
            scenario.handover.position_m,
            rotation_from_rpy(scenario.handover.orientation_rpy),
            home_position_m=(home[0], home[1], home[2]),
        )
        tracker = EpisodeTracker()
        # Spawned, not forked: a forked writer would inherit the RTDE sockets and threads.
        recorder = open_recorder(out_dir, start_method="spawn")
        progress = Progress(None if args.json else sys.stderr, f"ur {args.robot_ip}")
        wall_start = time.perf_counter()
        try:
            drive(
                loop, _BackendPaced(clock), scenario.time_limit_s, tracker, None, recorder, progress
            )
        except BackendError as exc:  # connection lost, protective stop: the arm holds
            lost = str(exc)
        finally:
            recorder.close()
            progress.close()
        wall_s = time.perf_counter() - wall_start
    summary = {"scenario": scenario.name, "backend": "ur", "robot_ip": args.robot_ip}
    summary.update(tracker.summary(loop, wall_s, wall_s))
    if lost is not None:
        summary["outcome"] = "fault"
        summary["fault_reason"] = f"backend: {lost}"
    summary["clock"] = clock.stats().as_dict()
    summary["out_dir"] = str(out_dir)
    finish_outputs(Path(out_dir), summary)
    if args.json:
        sys.stdout.write(json.dumps(summary, indent=2) + "\n")
    else:
        stats = summary["clock"]
        slack = stats.get("slack_median_s")
        slack_txt = f"{slack * 1e3:.2f} ms" if isinstance(slack, float) else "n/a"
        sys.stderr.write(
            f"{summary['outcome']}: {stats['overruns']} overruns, median slack "
            f"{slack_txt}; summary in {out_dir}\n"
        )
    return 0 if summary["outcome"] != "fault" else 1
