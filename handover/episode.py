"""One simulated handover episode: the simulated UR5e, the person, the controller, the verdict.

:func:`run_episode` builds the world from a :class:`~handover.world.scenario.Scenario`
(the simulator gets the object's truth and the sensor overrides; the person gets the
timeline), runs :class:`~handover.loop.HandoverLoop` on the simulator's clock until the
controller finishes or the time limit, judges the outcome from the simulator's ground truth
and writes ``summary.json`` (and the episode log) to the output folder.

Determinism: one seed per scenario; the simulator and the person draw from generators
spawned from it, and nothing reads the wall clock except the compute-time measurement and
``--realtime`` pacing, neither of which changes any result.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TextIO

import numpy as np
import pinocchio as pin

from behaviors.config import ControllerConfig
from behaviors.controller import ControllerOutputs, HandoverController
from handover.clock import LoopClock, SimClock
from handover.config import SIM_CONFIGS, load_dataclass
from handover.loop import (
    NO_CONTACT_N,
    HandoverLoop,
    frozen_heap,
    gesture_event_dict,
    rotation_from_rpy,
)
from handover.record.cycle import CycleRecord
from handover.world.outcome import judge_outcome
from handover.world.person import SimulatedPerson
from handover.world.scenario import FaultSpec, Scenario
from handover.world.sim_params import load_sim_params
from perception.detector import GestureDetector
from robot.backend import Backend
from robot.compensation import CompensationSettings
from robot.model import ROBOTIQ_2F85, InertialParams, UR5eModel
from robot.motion import MotionLimits, solve_ik
from robot.sim.backend import SimUR5e

#: Where the object is picked and the arm retreats to: flange position, base frame [m].
HOME_POSITION_M = (0.35, 0.2, 0.25)
#: A joint configuration near the home pose, elbow up (IK seed) [rad].
HOME_SEED_RAD = np.array([3.324, -1.646, 2.294, -2.219, -1.571, -1.389])
#: Cycles at rest before the controller starts, to zero the sensor (like zeroFtSensor).
ZERO_CYCLES = 100
#: Cycles the episode runs on after the controller finishes (the log shows the end state).
TAIL_CYCLES = 50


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


def load_controller_config(path: Path | None) -> ControllerConfig:
    """The controller configuration from ``path`` or the shipped ``controller.toml``."""
    return load_dataclass(ControllerConfig, path or SIM_CONFIGS / "controller.toml")


def payload_truth(scenario: Scenario) -> InertialParams:
    """The simulated object's inertial parameters: the scenario's mass and COM, a solid cube
    of 8 cm for the inertia."""
    m = scenario.payload.mass_kg
    i = m * 0.08**2 / 6.0
    return InertialParams(m, scenario.payload.com_m, (i, i, i, 0.0, 0.0, 0.0))


class _FaultSchedule:
    """Injects the scenario's sensor faults at their phase times."""

    def __init__(self, faults: tuple[FaultSpec, ...]) -> None:
        self._pending = sorted(faults, key=lambda f: f.at_s)
        self.injected: list[dict[str, Any]] = []

    def step(self, t_s: float, phase_start: dict[str, float], sim: SimUR5e) -> None:
        if not self._pending:  # the usual case: skip copying the (empty) list every cycle
            return
        for fault in list(self._pending):
            start = phase_start.get(fault.phase)
            if start is not None and t_s >= start + fault.at_s - 1e-9:
                sim.inject_sensor_fault(fault.kind, fault.duration_s, fault.magnitude)
                self.injected.append({"t": round(t_s, 4), "kind": fault.kind})
                self._pending.remove(fault)


#: See :attr:`EpisodeOptions.observer`.
CycleObserver = Callable[[CycleRecord, ControllerOutputs], bool]


def episode_rngs(scenario: Scenario) -> tuple[np.random.Generator, np.random.Generator]:
    """The simulator's and the person's generators, spawned from the scenario's seed."""
    sim_rng, person_rng = np.random.default_rng(scenario.seed).spawn(2)
    return sim_rng, person_rng


class CycleHook(Protocol):
    """What acts on each cycle's record after the controller ran (the simulated world)."""

    def after_cycle(self, record: CycleRecord) -> None: ...


class SimWorld:
    """The simulated world around the loop: the person's contacts, the scheduled sensor
    faults and the ground truth each cycle records (``/truth``)."""

    def __init__(
        self, sim: SimUR5e, model: UR5eModel, person: SimulatedPerson, faults: _FaultSchedule
    ) -> None:
        self.sim = sim
        self.model = model
        self.person = person
        self.faults = faults
        self.phase_start: dict[str, float] = {}
        self._touching = False
        # Own kinematics data (one frame's placement instead of all frames': ~2 us instead of
        # ~6 us), and a bound method made once instead of a new closure every cycle (speed).
        self._kinematics = model.model.createData()
        self._q_rad = np.zeros(6)
        self._rotation = self._rotation_base_sensor
        self._truth_key: tuple[Any, ...] | None = None
        self._truth: dict[str, Any] = {}

    def _rotation_base_sensor(self) -> np.ndarray:
        """The sensor's (= flange's) orientation in the base frame (3, 3) at this cycle's q:
        the numbers of :meth:`UR5eModel.flange_pose`, bit for bit.

        Column-major like Pinocchio's own (Eigen's) matrices, on purpose: ``rotation.T @ v``
        rounds differently for a C-ordered copy, and the person's forces would change in the
        last bits (the tapper episode's readings did)."""
        model, data = self.model.model, self._kinematics
        pin.forwardKinematics(model, data, self._q_rad)
        placement = pin.updateFramePlacement(model, data, self.model.flange_frame_id)
        return placement.rotation.copy(order="F")  # a copy: the view would outlive placement

    def after_cycle(self, record: CycleRecord) -> None:
        """Act for the coming period: start phases, inject faults, apply the person's forces."""
        sim, person, t = self.sim, self.person, record.t_s
        if record.chart_state in ("transport", "present"):
            person.phase_started(record.chart_state, t)
            self.phase_start.setdefault(record.chart_state, t)
        self.faults.step(t, self.phase_start, sim)
        truth = person.truth(t)
        sim.set_person_holding(truth.holding)
        self._q_rad = record.q_rad
        forces, points = person.step(t, self._rotation)
        if forces.shape[0]:
            sim.apply_contact(forces, points)
            self._touching = True
        elif self._touching:
            sim.clear_contact()
            self._touching = False
        st = sim.truth
        if st.object_taken:
            person.object_taken()
        key = (truth, st.object_attached, st.object_taken, st.object_dropped)
        if key != self._truth_key:  # most cycles: the same truth as the last one
            self._truth_key = key
            self._truth = {
                "grab_active": truth.grab_active,
                "holding": truth.holding,
                "take_start_s": truth.take_start_s,
                "actions": list(truth.actions),
                "object_attached": st.object_attached,
                "object_taken": st.object_taken,
                "object_dropped": st.object_dropped,
            }
        # One dict while nothing changes (read-only for every reader: the recorder, the
        # tracker, the tuner's observer): no new dict a cycle, and the writer's pickle of a
        # batch stores it once.
        record.truth = self._truth


def drive(
    loop: HandoverLoop,
    clock: LoopClock,
    time_limit_s: float,
    tracker: EpisodeTracker,
    world: CycleHook | None = None,
    recorder: Any = None,
    progress: Progress | None = None,
    observer: CycleObserver | None = None,
) -> None:
    """Zero the sensor at rest, then run the loop until the controller is done (plus a short
    tail for the log) or ``time_limit_s``, or until ``observer`` asks to stop. The same for
    the simulated and the real arm. The loop runs in :func:`handover.loop.frozen_heap`."""
    with frozen_heap():
        _drive(loop, clock, time_limit_s, tracker, world, recorder, progress, observer)


def _drive(
    loop: HandoverLoop,
    clock: LoopClock,
    time_limit_s: float,
    tracker: EpisodeTracker,
    world: CycleHook | None,
    recorder: Any,
    progress: Progress | None,
    observer: CycleObserver | None,
) -> None:
    backend = loop.backend
    for _ in range(ZERO_CYCLES):
        record = loop.observe()
        if recorder is not None:
            recorder.write(record)
        backend.sync()
        clock.wait()
    loop.compensator.rezero()
    if loop.maps_route:  # learned at start-up, nothing held
        for record in loop.map_route():
            if recorder is not None:
                recorder.write(record)
            backend.sync()
            clock.wait()
    # It saw the un-zeroed bias: start it on the zeroed signal, from zero contact.
    loop.detector.reset(baseline_n=NO_CONTACT_N)
    tail = -1
    overrun = False
    overruns_before = clock.overruns
    for _ in range(int(round(time_limit_s / backend.period_s))):
        record = loop.cycle(cycle_overrun=overrun)
        if world is not None:
            world.after_cycle(record)
        outputs = loop.last_outputs
        tracker.update(record, outputs.state if outputs is not None else "")
        if progress is not None:
            progress.update(record, tracker.final_state, loop)
        if recorder is not None:
            recorder.write(record)
        if observer is not None and outputs is not None and observer(record, outputs):
            break
        backend.sync()
        clock.wait()
        overrun = clock.overruns > overruns_before
        overruns_before = clock.overruns
        if tail < 0 and outputs is not None and outputs.done:
            tail = TAIL_CYCLES
        if tail >= 0:
            tail -= 1
            if tail < 0:
                break


def run_episode(scenario: Scenario, options: EpisodeOptions | None = None) -> dict[str, Any]:
    """Run ``scenario`` and return its summary (the ``summary.json`` keys)."""
    options = options or EpisodeOptions()
    config = options.controller or load_controller_config(options.config_path)
    params = load_sim_params(overrides=scenario.sensor)
    sim_rng, person_rng = episode_rngs(scenario)

    model = UR5eModel(tool=ROBOTIQ_2F85)
    rotation = rotation_from_rpy(scenario.handover.orientation_rpy)
    q_home = solve_ik(model, pin.SE3(rotation, np.array(HOME_POSITION_M)), HOME_SEED_RAD)
    sim = SimUR5e(params, payload_truth(scenario), sim_rng, q_home)
    handover_xy = np.array(scenario.handover.position_m[:2])
    away = np.r_[handover_xy / np.linalg.norm(handover_xy), 0.0]
    person = SimulatedPerson(scenario.taker, person_rng, scenario.payload.mass_kg, away)
    world = SimWorld(sim, model, person, _FaultSchedule(scenario.faults))
    loop = build_loop(sim, model, config, scenario.handover.position_m, rotation)
    out_dir = make_out_dir(options.out_dir, scenario.name) if options.write else None
    recorder = open_recorder(out_dir)
    progress = Progress(options.stream if options.progress else None, scenario.name)
    clock = SimClock(sim.period_s, realtime=options.realtime)
    tracker = EpisodeTracker()
    wall_start = time.perf_counter()
    try:
        drive(
            loop,
            clock,
            scenario.time_limit_s,
            tracker,
            world,
            recorder,
            progress,
            options.observer,
        )
        wall_s = time.perf_counter() - wall_start
        summary = tracker.summary(loop, sim.steps * sim.period_s, wall_s)
        summary = {"scenario": scenario.name, "seed": scenario.seed, **summary}
        summary["expected"] = scenario.expect
        summary["passed"] = summary["outcome"] == scenario.expect
        summary["t_presented"] = _r(world.phase_start.get("present"))
        summary["faults_injected"] = world.faults.injected
        summary["out_dir"] = str(out_dir) if out_dir is not None else None
        if recorder is not None:
            recorder.write_metadata(
                {"summary": json.dumps(summary), "setup": episode_metadata(scenario, config)}
            )
    finally:
        if recorder is not None:
            recorder.close()
        progress.close()
    if out_dir is not None:
        finish_outputs(out_dir, summary)
    return summary


def episode_metadata(scenario: Scenario, config: ControllerConfig) -> dict[str, Any]:
    """What a replay needs to rebuild the controller of this episode."""
    return {
        "scenario": scenario.name,
        "handover_position_m": list(scenario.handover.position_m),
        "orientation_rpy": list(scenario.handover.orientation_rpy),
        "home_position_m": list(HOME_POSITION_M),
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
    compensation: CompensationSettings | None = None,
) -> HandoverLoop:
    """The controller stack (controller, shipped detector, Ruckig limits) on ``backend``.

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
        compensation=compensation,
        route_m=(home_position_m, handover_position_m),
    )


def finish_outputs(out_dir: Path, summary: dict[str, Any]) -> None:
    """Write ``summary.json`` and the timeline PNG beside the episode's MCAP."""
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    from handover.record.mcap_log import read_episode
    from handover.record.timeline import plot_timeline

    plot_timeline(read_episode(out_dir / "episode.mcap"), out_dir / "timeline.png")


class EpisodeTracker:
    """Collects the summary's facts as the episode runs (from what each cycle recorded)."""

    def __init__(self) -> None:
        self.states: list[dict[str, Any]] = []
        self.events: list[dict[str, Any]] = []
        self.compute_us: list[float] = []
        self.compute_cpu_us: list[float] = []
        self.max_force_n = 0.0
        self.t_release_cmd: float | None = None
        self.t_take_start: float | None = None
        self.t_released: float | None = None
        self.held_at_open: bool | None = None  # simulation only: did the person hold it
        self.final_state = ""

    def update(self, record: CycleRecord, state: str) -> None:
        if record.chart_state is not None:
            self.states.append({"t": round(record.t_s, 4), "state": record.chart_state})
        self.final_state = state
        for event in record.events:
            self.events.append(gesture_event_dict(event))
        self.compute_us.append(record.compute_us)
        self.compute_cpu_us.append(record.compute_cpu_us)
        f = record.wrench_contact_sensor
        force = math.hypot(f[0], f[1], f[2])
        if force > self.max_force_n:  # NaN compares false
            self.max_force_n = force
        truth = record.truth or {}
        if self.t_release_cmd is None and record.chart_state == "releasing":
            self.t_release_cmd = record.t_s
            self.t_take_start = truth.get("take_start_s")
        if self.t_released is None and self.t_release_cmd is not None:
            if "object_taken" in truth:  # the simulator says when the object left the fingers
                if truth["object_taken"] or truth["object_dropped"]:
                    self.t_released = record.t_s
                    self.held_at_open = bool(truth["object_taken"])
            elif record.gripper == "open":  # a real arm, or a replay: the gripper says so
                self.t_released = record.t_s
                if "holding" in truth:  # a replay of a simulated episode knows the person
                    self.held_at_open = bool(truth["holding"])

    def summary(self, loop: HandoverLoop, t_end_s: float, wall_s: float) -> dict[str, Any]:
        """The summary keys this tracker knows (the caller adds the scenario's)."""
        outputs = loop.last_outputs
        faulted = outputs is not None and outputs.outcome == "fault"
        if self.held_at_open is None and self.t_released is not None:
            # A real arm has no ground truth: the controller's verify step decides.
            outcome: str = (outputs.outcome or "kept") if outputs is not None else "kept"
        else:
            outcome = judge_outcome(
                chart_faulted=faulted,
                gripper_opened_at_s=self.t_released,
                person_held_at_open=bool(self.held_at_open),
            )
        latency = None
        if self.t_release_cmd is not None and self.t_take_start is not None:
            latency = round(self.t_release_cmd - self.t_take_start, 4)
        us = np.asarray(self.compute_us) if self.compute_us else np.zeros(1)
        cpu = np.asarray(self.compute_cpu_us) if self.compute_cpu_us else np.zeros(1)
        return {
            "outcome": outcome,
            "t_take_start": _r(self.t_take_start),
            "t_release_cmd": _r(self.t_release_cmd),
            "t_released": _r(self.t_released),
            "release_latency_s": latency,
            "max_contact_force_n": round(self.max_force_n, 3),
            "cycle_time_us": {
                "p50": round(float(np.percentile(us, 50)), 1),
                "p99": round(float(np.percentile(us, 99)), 1),
                "max": round(float(us.max()), 1),
            },
            "cycle_cpu_us": {
                "p50": round(float(np.percentile(cpu, 50)), 1),
                "p99": round(float(np.percentile(cpu, 99)), 1),
                "max": round(float(cpu.max()), 1),
            },
            "rtf": round(t_end_s / wall_s, 2) if wall_s > 0 else None,
            "duration_s": round(t_end_s, 3),
            "final_state": self.final_state,
            "fault_reason": outputs.fault_reason if outputs is not None else None,
            "identified_mass_kg": (
                round(loop.grasp.mass_kg, 4) if loop.grasp is not None else None
            ),
            "events": self.events,
            "states": self.states,
        }


def _r(value: float | None) -> float | None:
    return None if value is None else round(value, 4)


class Progress:
    """State changes and gesture events as they happen, and a live one-line status."""

    def __init__(self, stream: TextIO | None, name: str) -> None:
        self._stream = stream
        self._name = name
        self._tty = bool(stream is not None and stream.isatty())
        self._last_status = -1.0

    def update(self, record: CycleRecord, state: str, loop: HandoverLoop) -> None:
        if self._stream is None:
            return
        lines = []
        if record.chart_state is not None:
            lines.append(f"{record.t_s:8.3f} s  state   -> {record.chart_state}")
        for event in record.events:
            tag = " (revised)" if event.revision else ""
            lines.append(f"{record.t_s:8.3f} s  gesture {event.kind:6s} {event.gesture.value}{tag}")
        if lines:
            self._clear()
            self._stream.write("\n".join(lines) + "\n")
        if self._tty and record.t_s - self._last_status >= 0.1:
            self._last_status = record.t_s
            force = float(np.linalg.norm(record.wrench_contact_sensor[:3]))
            self._stream.write(
                f"\r{self._name}: t {record.t_s:6.2f} s | {state:12s} | "
                f"{loop.detector.current.value:10s} | contact {force:5.1f} N | "
                f"held {record.held_mass_kg:5.2f} kg "
            )
            self._stream.flush()

    def _clear(self) -> None:
        if self._tty and self._stream is not None:
            self._stream.write("\r\033[K")

    def close(self) -> None:
        self._clear()


def make_out_dir(out_dir: Path | None, name: str) -> Path:
    """``out_dir``, or a new folder ``runs/<date>-<time>-<name>``."""
    if out_dir is not None:
        out = out_dir
    else:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        out = Path("runs") / f"{stamp}-{name}"
        n = 1
        while out.exists():
            n += 1
            out = Path("runs") / f"{stamp}-{name}-{n}"
    out.mkdir(parents=True, exist_ok=True)
    return out


def open_recorder(out_dir: Path | None, start_method: str | None = None) -> Any:
    """An episode recorder writing ``out_dir/episode.mcap``, or None without a folder.
    ``start_method``: how its writer process starts (see ``EpisodeRecorder``)."""
    if out_dir is None:
        return None
    from handover.record.mcap_log import EpisodeRecorder

    return EpisodeRecorder(out_dir / "episode.mcap", start_method=start_method)
