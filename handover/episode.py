"""One simulated handover episode: the simulated UR5e, the person, the controller, the verdict.

:func:`run_episode` builds the world from a :class:`~handover.world.scenario.Scenario`
(the simulator gets the object's truth and the sensor overrides; the person gets the
timeline), runs :class:`~handover.loop.HandoverLoop` on the simulator's clock until the
controller finishes or the time limit, judges the outcome from the simulator's ground truth
and writes ``summary.json`` (and the episode log) to the output folder. The parts live beside
it: the simulated world in :mod:`handover.world.sim_world`, the cycle-by-cycle driver in
:mod:`handover.drive`, the summary's facts in :mod:`handover.episode_tracker`, the terminal
display in :mod:`handover.progress`, the output folder and files in
:mod:`handover.episode_files`. :func:`build_loop` assembles the controller stack for any
backend (the demo, the real arm, a replay).

Determinism: one seed per scenario; the simulator and the person draw from generators
spawned from it, and nothing reads the wall clock except the compute-time measurement and
``--realtime`` pacing, neither of which changes any result.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TextIO

import numpy as np
import pinocchio as pin

from behaviors.config import ControllerConfig, check_upper_bounds
from behaviors.controller import HandoverController
from handover.clock import LoopClock, SimClock
from handover.commands.checks import json_text
from handover.config import SIM_CONFIGS, load_dataclass
from handover.drive import CycleObserver, World, drive
from handover.episode_files import finish_outputs, make_out_dir, open_recorder
from handover.episode_tracker import EpisodeTracker
from handover.errors import ConfigError
from handover.loop import Compensator, CycleProbe, HandoverLoop, rotation_from_rpy
from handover.progress import Progress
from handover.signals import deferred, raise_if_interrupted, stop_reason
from handover.world.outcome import judge_state_path
from handover.world.scenario import Scenario
from handover.world.sim_world import build_sim_world
from perception.detector import GestureDetector
from perception.errors import ParameterError
from robot.backend import Backend
from robot.compensation import CompensationSettings
from robot.ik import solve_ik
from robot.model import ROBOTIQ_2F85, InertialParams, UR5eModel
from robot.sim.backend import SimUR5e
from robot.trajectory import MotionLimits

#: Where the object is picked and the arm retreats to: flange position, base frame [m].
HOME_POSITION_M = (0.35, 0.2, 0.25)
#: A joint configuration near the home pose, elbow up (IK seed) [rad].
HOME_SEED_RAD = np.array([3.324, -1.646, 2.294, -2.219, -1.571, -1.389])


@dataclass(frozen=True)
class EpisodeOptions:
    """How to run an episode (none of these change the simulated physics)."""

    config_path: Path | None = None  # controller TOML (default sim_configs/controller.toml)
    controller: ControllerConfig | None = None  # or a config object (the tuner's candidates)
    out_dir: Path | None = None  # default runs/<time>-<scenario>; None + write=False: no files
    write: bool = True  # write summary.json, episode.mcap and timeline.png
    realtime: bool = False
    progress: bool = True  # state changes and gesture events on stderr, and a status line
    stream: TextIO = field(default=sys.stderr, repr=False, compare=False)
    #: Called after every control cycle (world and tracker updated) with the cycle's record
    #: and the controller's outputs; returning True ends the episode there (the tuner's
    #: shared reference episodes). It only reads: the episode up to the stop is unchanged.
    observer: CycleObserver | None = field(default=None, repr=False, compare=False)
    #: Handed every cycle's record after the recorder (``write(record)``): the live viewer's
    #: feed (``handover.view.feed.ViewerFeed``), which never blocks and sends nothing back.
    #: The caller owns it (closes it after the episode).
    viewer: Any = field(default=None, repr=False, compare=False)

    #: Times the loop's stages (``handover bench``); None: the loop measures its total only.
    probe: CycleProbe | None = field(default=None, repr=False, compare=False)
    #: Handed the episode's loop once it is built, before the first cycle: the tuner's
    #: reference episodes fork the episode in the observer (handover.tune.shared) and reach
    #: the controller of the fork through it. Nothing else changes.
    on_loop: Callable[[HandoverLoop], None] | None = field(default=None, repr=False, compare=False)

    #: Draw timeline.png (with ``write``); the fault soak writes only the log and summary.
    plot: bool = True
    #: The fault soak's hook (benchmarks and tests only): wraps the world and the clock to
    #: inject a fault at a chart state (handover.world.fault_injection.StateFaultInjector).
    injector: FaultInjector | None = field(default=None, repr=False, compare=False)


class FaultInjector(Protocol):
    """What ``EpisodeOptions.injector`` is: it returns the world and clock to run with."""

    def attach(
        self, sim: SimUR5e, loop: HandoverLoop, world: World, clock: LoopClock
    ) -> tuple[World, LoopClock]: ...


def home_configuration(
    model: UR5eModel,
    rotation_base: np.ndarray,
    home_position_m: tuple[float, float, float] = HOME_POSITION_M,
) -> np.ndarray:
    """The joint configuration [rad] that puts the flange at ``home_position_m`` (base frame,
    default :data:`HOME_POSITION_M`) with the orientation ``rotation_base`` (3x3, base frame),
    elbow up."""
    return solve_ik(model, pin.SE3(rotation_base, np.array(home_position_m)), HOME_SEED_RAD)


def load_controller_config(path: Path | None) -> ControllerConfig:
    """The controller configuration from ``path`` or the shipped ``controller.toml``, its
    numbers within their physical bounds (``behaviors.config.check_upper_bounds``)."""
    source = path or SIM_CONFIGS / "controller.toml"
    config = load_dataclass(ControllerConfig, source)
    try:
        check_upper_bounds(config)
    except ParameterError as exc:
        raise ConfigError(str(source), exc.field, f"{exc.reason} (got {exc.value!r})") from None
    return config


def run_episode(scenario: Scenario, options: EpisodeOptions | None = None) -> dict[str, Any]:
    """Run ``scenario`` and return its summary (the ``summary.json`` keys)."""
    options = options or EpisodeOptions()
    config = options.controller or load_controller_config(options.config_path)
    model = UR5eModel(tool=ROBOTIQ_2F85)
    rotation = rotation_from_rpy(scenario.handover.orientation_rpy)
    home = pick_position(scenario)
    sim_world = build_sim_world(scenario, model, home_configuration(model, rotation, home))
    sim = sim_world.sim
    loop = build_loop(
        sim,
        model,
        config,
        scenario.handover.position_m,
        rotation,
        home_position_m=home,
        probe=options.probe,
    )
    if options.on_loop is not None:
        options.on_loop(loop)
    out_dir = make_out_dir(options.out_dir, scenario.name) if options.write else None
    progress = Progress(options.stream if options.progress else None, scenario.name)
    world: World = sim_world
    clock: LoopClock = SimClock(sim.period_s, realtime=options.realtime)
    if options.injector is not None:  # the fault soak's hook
        world, clock = options.injector.attach(sim, loop, world, clock)
    tracker = EpisodeTracker()
    # A stop signal during the episode is a safe stop, then a complete log and summary
    # (handover.signals): it is only recorded until the files are written.
    with deferred():
        recorder = open_recorder(out_dir)
        wall_start = time.perf_counter()
        try:
            if recorder is not None:  # first, so that a log cut short still replays
                recorder.write_metadata({"setup": episode_metadata(scenario, config)})
            drive(
                loop,
                clock,
                scenario.time_limit_s,
                tracker,
                world,
                recorder,
                progress,
                options.observer,
                options.viewer,
            )
            wall_s = time.perf_counter() - wall_start
            summary = tracker.summary(loop, sim.steps * sim.period_s, wall_s)
            summary = {"scenario": scenario.name, "seed": scenario.seed, **summary}
            summary["expected"] = scenario.expect
            summary["path_difference"] = judge_state_path(
                scenario.expect_states, scenario.forbid_states, summary["states"]
            )
            summary["passed"] = (
                summary["outcome"] == scenario.expect and summary["path_difference"] is None
            )
            t_presented = sim_world.phase_start.get("present")
            summary["t_presented"] = None if t_presented is None else round(t_presented, 4)
            summary["faults_injected"] = sim_world.faults.injected
            if options.realtime:  # paced by the wall clock: its overruns and slack
                summary["clock"] = clock.stats().as_dict()
            summary["out_dir"] = str(out_dir) if out_dir is not None else None
            signal_name = stop_reason()
            # Interrupted: the stop was taken, or came before the controller started; a
            # signal after the chart's own end leaves the episode's outcome as it is.
            if signal_name is not None and (
                tracker.t_stop_request is not None or not tracker.final_state
            ):
                mark_interrupted(summary, signal_name, tracker.t_stop_request)
            if recorder is not None:
                recorder.write_metadata({"summary": json_text(summary).rstrip()})
        finally:
            if recorder is not None:
                recorder.close()
            progress.close()
        if out_dir is not None:
            finish_outputs(out_dir, summary, plot=options.plot)
    # A signal while the files were written was only recorded: the command ends now.
    if stop_reason() is not None:
        raise_if_interrupted(interrupted_line(summary, out_dir))
    return summary


def mark_interrupted(summary: dict[str, Any], signal_name: str, t_s: float | None) -> None:
    """Mark ``summary`` as ended by a stop signal: ``outcome`` "interrupted" (a summary value
    only, never a scenario's ``expect``), the chart's own outcome kept as ``outcome_at_stop``,
    the signal's name and the episode time [s] of the cycle that took the stop request."""
    summary["outcome_at_stop"] = summary["outcome"]
    summary["outcome"] = "interrupted"
    summary["passed"] = False
    summary["interrupted_by"] = signal_name
    summary["t_interrupted"] = t_s


def interrupted_line(summary: dict[str, Any], out_dir: Path | None) -> str:
    """The one line a stop signal leaves on stderr: what happened and where the files are
    (also for a signal that came after the episode's own end, while its files were written)."""
    where = (
        f"log {out_dir / 'episode.mcap'}, summary {out_dir / 'summary.json'}"
        if out_dir is not None
        else "no files written"
    )
    if summary.get("outcome") != "interrupted":
        signal_name = stop_reason()
        return f"stopped by {signal_name} after the episode ended ({summary['outcome']}); {where}"
    t_s = summary.get("t_interrupted")
    when = f"at t = {t_s:.3f} s" if isinstance(t_s, float) else "before the controller started"
    state = summary.get("final_state") or "not started"
    return f"stopped by {summary.get('interrupted_by')} {when}: chart {state}; {where}"


def pick_position(scenario: Scenario) -> tuple[float, float, float]:
    """Where the episode's robot picks the object up and retreats to (flange, base frame [m]):
    the scenario's ``handover.pick_position_m``, else :data:`HOME_POSITION_M`."""
    pick = scenario.handover.pick_position_m
    return HOME_POSITION_M if pick is None else pick


def episode_metadata(scenario: Scenario, config: ControllerConfig) -> dict[str, Any]:
    """What a replay needs to rebuild the controller of this episode."""
    return {
        "scenario": scenario.name,
        "handover_position_m": list(scenario.handover.position_m),
        "orientation_rpy": list(scenario.handover.orientation_rpy),
        "home_position_m": list(pick_position(scenario)),
        "time_limit_s": scenario.time_limit_s,
        "expect": scenario.expect,
        "controller": dataclasses.asdict(config),
    }


def build_loop(
    backend: Backend,
    model: UR5eModel,
    config: ControllerConfig,
    handover_position_m: tuple[float, float, float],
    rotation: np.ndarray,
    tool: InertialParams = ROBOTIQ_2F85,
    home_position_m: tuple[float, float, float] = HOME_POSITION_M,
    compensator: Compensator | None = None,
    compensation: CompensationSettings | None = None,
    probe: CycleProbe | None = None,
) -> HandoverLoop:
    """The controller stack (controller, shipped detector, Ruckig limits) on ``backend``.
    ``compensator``: where the contact wrench comes from (default: the wrist compensation
    with ``compensation``'s settings; its start-up route map runs from home to the handover
    pose).

    The detector's network runs in numpy, on one thread (torch, if something else imported
    it, is held to one thread too): for a window this small, more threads only add
    synchronisation, and the other core belongs to the simulator or the OS. Numpy's BLAS
    too: its second thread spun after every network window, about 9 % of a core in an
    episode, taken from the other tuning worker or the recorder's writer.
    """
    from threadpoolctl import threadpool_limits

    if "torch" in sys.modules:  # the detector itself runs without torch (numpy)
        sys.modules["torch"].set_num_threads(1)
    threadpool_limits(limits=1)
    controller = HandoverController(config, home_position_m, handover_position_m)
    limits = MotionLimits(
        config.speeds.max_velocity_rad_s,
        config.speeds.max_acceleration_rad_s2,
        config.speeds.max_jerk_rad_s3,
    )
    return HandoverLoop(
        backend,
        model,
        controller,
        GestureDetector.default(),
        tool,
        rotation,
        limits,
        compensator=compensator,
        compensation=compensation,
        route_m=(home_position_m, handover_position_m),
        probe=probe,
    )
