"""``handover demo --backend ur``: the same loop on a real UR5e through ur-rtde.

Run end to end against the project's UR controller emulator (``handover ur-emulator``) through
the real ur-rtde; not against a robot (see :mod:`robot.ur_rtde` for what only a robot can
show). What differs from the simulation: the backend is :class:`robot.ur_rtde.UrRtdeBackend`,
paced by the controller's own 500 Hz RTDE stream (each cycle ends when the next package has
arrived; ``pacing = "period"`` in ``[ur]`` paces it by an absolute-deadline clock instead),
and an overrun (the stream moved on by two packages during one cycle) is reported to the
controller: one late cycle is ridden out (the servo keeps its last target), and
``overrun_cycles_max`` in a row take the safe stop (the arm brakes and holds, the object
kept); there is no simulated
person and no ground truth, so the outcome is the controller's own (``released`` once its
verify step saw the load leave the sensor). The object is picked where the arm stands at
start (home), and presented at the scenario's ``[handover]`` pose, so the same scenario
files serve.

Before anything is uploaded, the dashboard's loaded program is read: an emulator names its
scenario there (``/programs/handover-emulator/<name>.urp``) and a different ``--scenario``
is refused; a real robot's program is not checked.

How an episode ends on the arm's side:

- The arm's controller stopped it (protective stop, emergency stop, program stopped, power):
  the backend raises :class:`~robot.errors.RobotStopped`, and :func:`end_on_robot_stop` is the
  one place that turns it into the episode's end: the chart's safe stop
  (:meth:`handover.loop.HandoverLoop.stop_on_arm`: the state ``stopped``, ``stop_reason``
  naming the stop, ``robot_stop`` with its kind in the summary), nothing commanded again (the
  arm holds where its controller stopped it, the gripper as it was).
- The connection is lost (or the stream stale): a fault with the backend's error; the
  gripper is never commanded again.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from behaviors.config import ControllerConfig
from handover.clock import ClockStats, DeadlineClock
from handover.config import from_mapping, load_toml
from handover.drive import drive
from handover.episode import build_loop, load_controller_config
from handover.episode_files import finish_outputs, make_out_dir, open_recorder
from handover.episode_tracker import EpisodeTracker
from handover.errors import ConfigError, UserError
from handover.loop import HandoverLoop, rotation_from_rpy
from handover.progress import Progress
from handover.world.scenario import Scenario, load_scenario
from robot.errors import BackendError, RobotStopped
from robot.model import ROBOTIQ_2F85, UR5eModel
from robot.ur_preflight import emulator_scenario, read_dashboard
from robot.ur_rtde import UrRtdeBackend, UrRtdeConfig, import_ur_rtde, set_realtime_priority


class _StreamPaced:
    """The loop clock when the backend's ``sync()`` waits for the controller's stream."""

    def __init__(self, backend: UrRtdeBackend) -> None:
        self._backend = backend
        self._start: float | None = None  # the first cycle's end

    @property
    def period_s(self) -> float:
        return self._backend.period_s

    @property
    def t_s(self) -> float:
        return 0.0 if self._start is None else time.perf_counter() - self._start

    @property
    def overruns(self) -> int:
        return self._backend.stream_overruns

    def wait(self) -> float:
        if self._start is None:
            self._start = time.perf_counter()
        return 0.0

    def stats(self) -> ClockStats:
        b = self._backend
        slacks = list(b.stream_slacks)
        elapsed = self.t_s
        return ClockStats(
            cycles=b.stream_cycles,
            overruns=b.stream_overruns,
            skipped_ticks=b.stream_missed,
            slack_median_s=statistics.median(slacks) if slacks else math.nan,
            slack_min_s=min(slacks) if slacks else math.nan,
            rate_hz=(b.stream_cycles - 1) / elapsed if elapsed > 0 else math.nan,
            target_hz=1.0 / b.period_s,
            rate_warnings=0,
        )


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


def check_scenario(robot_ip: str, scenario: str) -> str | None:
    """The emulator's scenario at ``robot_ip`` (None for a robot); UserError on a mismatch
    or when the dashboard server does not answer."""
    try:
        loaded = read_dashboard(robot_ip).loaded_program
    except BackendError as exc:
        raise UserError(f"cannot reach the UR5e at {robot_ip}: {exc}") from exc
    emulated = emulator_scenario(loaded)
    if emulated is not None and emulated != scenario:
        raise UserError(
            f"the UR controller emulator at {robot_ip} runs scenario {emulated!r}, this run "
            f"asks for {scenario!r}: start the emulator with --scenario {scenario} or pass "
            f"--scenario {emulated}"
        )
    return emulated


def end_on_robot_stop(
    loop: HandoverLoop, stop: RobotStopped, tracker: EpisodeTracker, recorder: Any
) -> None:
    """The episode ends because the arm's own controller stopped it (see the module
    docstring): the chart's safe stop, naming it, tracked and logged like a cycle. Nothing
    is commanded to the arm again."""
    record = loop.stop_on_arm(f"robot stopped: {stop.reason}")
    if record is not None and loop.last_outputs is not None:
        tracker.update(record, loop.last_outputs.state)
        recorder.write(record)


def run_real(args: argparse.Namespace) -> int:
    """Run one handover on the UR5e at ``args.robot_ip``; return the CLI exit code."""
    scenario = load_scenario(args.scenario)
    config = load_controller_config(args.config)
    ur = load_ur_config(args.ur_config, args.robot_ip)
    import_ur_rtde()  # without the real extra: the one line that says how to install it
    emulated = check_scenario(args.robot_ip, scenario.name)
    model = UR5eModel(tool=ROBOTIQ_2F85)
    deadline = DeadlineClock(ur.period_s) if ur.pacing == "period" else None
    try:
        restore_scheduling = set_realtime_priority(ur.realtime_priority)  # ur-rtde's threads
    except BackendError as exc:  # the user's setting: not permitted here
        raise UserError(str(exc)) from exc
    try:
        return _run_connected(args, scenario, config, ur, emulated, model, deadline)
    finally:
        restore_scheduling()


def _run_connected(
    args: argparse.Namespace,
    scenario: Scenario,
    config: ControllerConfig,
    ur: UrRtdeConfig,
    emulated: str | None,
    model: UR5eModel,
    deadline: DeadlineClock | None,
) -> int:
    try:
        connected = UrRtdeBackend(ur, pacer=deadline)
    except BackendError as exc:  # no robot at that address, or not ready: the user's to fix
        raise UserError(str(exc)) from exc
    clock: _StreamPaced | _BackendPaced = (
        _StreamPaced(connected) if deadline is None else _BackendPaced(deadline)
    )
    out_dir = make_out_dir(args.out, f"ur-{scenario.name}")  # only once connected
    lost: str | None = None
    stopped: RobotStopped | None = None
    with connected as backend:
        try:
            q0 = np.asarray(backend.read().q_rad)
        except BackendError as exc:  # before anything moved: the robot is not ready
            raise UserError(f"the UR5e at {ur.robot_ip} is not ready: {exc}") from exc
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
            drive(loop, clock, scenario.time_limit_s, tracker, None, recorder, progress)
        except RobotStopped as exc:  # the arm's controller stopped it: the arm holds
            stopped = exc
            end_on_robot_stop(loop, exc, tracker, recorder)
        except BackendError as exc:  # connection lost: the gripper is not commanded again
            lost = str(exc)
        finally:
            recorder.close()
            progress.close()
        wall_s = time.perf_counter() - wall_start
    summary: dict[str, object] = {
        "scenario": scenario.name,
        "backend": "ur",
        "robot_ip": args.robot_ip,
        "emulator_scenario": emulated,
    }
    summary.update(tracker.summary(loop, wall_s, wall_s))
    if stopped is not None:
        summary["robot_stop"] = {"kind": stopped.kind, "reason": stopped.reason}
    elif lost is not None:
        summary["outcome"] = "fault"
        summary["fault_reason"] = f"backend: {lost}"
    summary["clock"] = clock.stats().as_dict()
    summary["out_dir"] = str(out_dir)
    finish_outputs(Path(out_dir), summary)
    if args.json:
        sys.stdout.write(json.dumps(summary, indent=2) + "\n")
    else:
        stats = clock.stats().as_dict()
        slack = stats.get("slack_median_s")
        slack_txt = f"{slack * 1e3:.2f} ms" if isinstance(slack, float) else "n/a"
        why = ""
        if summary["outcome"] == "fault":
            why = f" ({summary['fault_reason']}; the gripper was not opened)"
        elif summary.get("stop_reason") is not None:
            why = f" (stopped: {summary['stop_reason']})"
        sys.stderr.write(
            f"{summary['outcome']}{why}: {stats['overruns']} overruns, median slack "
            f"{slack_txt}; summary in {out_dir}\n"
        )
    return 0 if summary["outcome"] != "fault" and summary.get("stop_reason") is None else 1
