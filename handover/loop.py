"""The 500 Hz control loop: one control cycle as named stages, in this order.

:class:`HandoverLoop` wires one backend (simulated or real) to the controller stack. One call
of :meth:`HandoverLoop.cycle` is one control cycle; the caller then lets the backend wait for
the next period (``backend.sync()``), so the simulator's own step is outside the measured
compute. The stages, each a method with one job:

1. **read** (``backend.read()``): joints, raw wrist wrench (sensor frame), gripper;
2. **compensate** (:meth:`_compensate`): the contact wrench (bias, load gravity and inertia
   removed) and the sensor's pose; the bias tracks drift only in states that allow it
   (``behaviors.states.NO_DRIFT_TRACKING``) and while the detector sees no contact;
3. **estimate the held load** (:meth:`_estimate_load`): the held mass (a low-pass of the
   upward contact force) and, while acquiring, the mean wrench of the grasp from which the
   object's centre of mass is identified;
4. **detect** (:meth:`_detect`): gesture events from the contact force (not before the
   object's load is modelled: its weight would read as contact);
5. **decide** (:meth:`_decide`): the controller's step: gripper command, motion commands and
   the sensing requests (re-zero the bias, the object's load on or off). The requests are
   applied in one place (:meth:`_apply_sensing_requests`), at the start of the next cycle,
   before its reading is compensated: the next reading is compensated under them, and the
   cycle that changed state does not also pay for the reconfiguration (docs/realtime.md);
6. **move** (:meth:`_move`): apply the new motion commands (a goal's IK solved ahead, or
   spread over the following cycles while the arm holds: :mod:`handover.planning`), take one
   step of planning on a quiet cycle, then the trajectory's sample for this cycle (Ruckig);
7. **command** (:meth:`_command`): the joint target, and the gripper when its command changes;
8. **record** (:meth:`_record`): the cycle's :class:`~handover.record.cycle.CycleRecord`, with
   the ground truth a simulated world hands in (``truth``), built once and never changed.

Every cycle is bounded (docs/realtime.md): no cycle solves a whole IK, sends more than one
chart event (the controller holds the rest back a cycle) or plans on a cycle that already
classifies, sends an event or reconfigures the sensing. :meth:`HandoverLoop.request_stop` is
the one entry point for a safe stop (a signal, the real arm's protective stop, an operator):
the controller's next decision takes the chart to ``stopped``. An optional
:class:`CycleProbe` (``probe``) times the stages for ``handover bench``; without one the
cycle measures only its total.

The chart's state after a cycle's decision sets how the next cycle senses (drift tracking,
detection, grasp tracking: one lookup per state change). The loop sees only what a real arm
gives (``Backend.read()``): it identifies the object's mass and centre of mass when it grasps
it and never reads the simulator's truth (it only passes ``truth`` on to the record).

Safety: a non-finite reading skips compensation, the load estimate and detection and reaches
the controller's fault rules as NaN; an exception in any stage faults the controller, and so
does a trajectory the motion planner refuses, in the same cycle; in every fault the gripper
command stays closed and the arm brakes to a stop.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np
import pinocchio as pin

from behaviors.commands import Hold, MotionCommand, MoveTo, Resume, Stop
from behaviors.controller import ControllerInputs, ControllerOutputs, HandoverController
from behaviors.states import BEFORE_LOAD_MODEL, NO_DRIFT_TRACKING, ChartState
from handover.planning import GoalKey, MotionPlanner, goal_key
from handover.record.cycle import CycleRecord
from perception.detector import GestureDetector
from perception.gestures import LABELS, GestureEvent
from robot.backend import Backend, GripperState, RobotState
from robot.compensation import (
    CompensationSettings,
    ContactWrench,
    JointAccelerationEstimator,
    WristCompensator,
    mounting_tilt,
)
from robot.errors import RobotError
from robot.identification import HeldMassEstimator
from robot.model import InertialParams, UR5eModel
from robot.route_map import RouteMapLearner
from robot.trajectory import JointTrajectory, MotionLimits

#: Time constant of the held-mass estimate [s]. The gate reads it every cycle, so its lag is
#: release latency; its noise at 10 ms (0.05 N, 5 g, from 0.15 N per sample) stays far under
#: the newton a firm grip's own wobble shows before any take (docs/tuning.md).
HELD_MASS_TAU_S = 0.01
#: The compensated contact force at rest once the bias and the load are modelled [N].
NO_CONTACT_N = (0.0, 0.0, 0.0)
#: The side of the solid cube whose inertia the loop assumes for an identified object [m].
#: The static identification does not observe inertia; at the slow speeds used near people
#: its rotational term is far below the sensor's noise (a 1 kg cube: 1e-3 kg m^2).
OBJECT_CUBE_SIDE_M = 0.08
#: Cycles of the grasp's last readings the mounting tilt is learned from (0.1 s at 500 Hz).
GRASP_RECENT_CYCLES = 50


def _frozen(value: np.ndarray) -> np.ndarray:
    value.setflags(write=False)
    return value


_IDENTITY3 = _frozen(np.eye(3))
#: What a non-finite reading is compensated to: nothing (shared, read-only).
_NO_CONTACT_SENSOR = _frozen(np.full(6, np.nan))
_NO_FORCE_BASE = _frozen(np.full(3, np.nan))

#: Gives the ground truth (the ``/truth`` record) at a cycle's time [s]; simulation only.
TruthSource = Callable[[float], dict[str, Any] | None]


class Compensator(Protocol):
    """What the loop needs of the wrist compensation: :class:`robot.compensation.WristCompensator`
    or a recorded contact wrench played back (``handover.replay.RecordedContact``).

    After :meth:`update`, ``rotation_base_sensor`` (3, 3) and ``sensor_position_base_m`` (3,)
    [m] are the sensor's pose in the base frame at that call's joint angles."""

    rotation_base_sensor: np.ndarray
    sensor_position_base_m: np.ndarray

    def update(
        self,
        q_rad: np.ndarray,
        dq_rad_s: np.ndarray,
        ddq_rad_s2: np.ndarray,
        wrench_raw_sensor: np.ndarray,
        contact_free: bool = False,
    ) -> ContactWrench: ...

    def rezero(self) -> np.ndarray: ...

    def set_load(self, load: InertialParams) -> None: ...


class CycleProbe(Protocol):
    """Times a cycle's stages (``handover bench``; :class:`handover.bench.StageProbe`).

    :meth:`begin` starts a cycle; :meth:`mark` ends the stage named (the time since the last
    mark is that stage's); :meth:`end` gives the cycle's record and what it called: Ruckig's
    update (``moved``) and a planning step (``planned``). The driver may mark more stages
    after :meth:`end` (the log written: ``record``; the simulated world: ``world``)."""

    def begin(self) -> None: ...

    def mark(self, stage: str) -> None: ...

    def end(
        self, record: CycleRecord, outputs: ControllerOutputs | None, moved: bool, planned: bool
    ) -> None: ...


class _Sensing(NamedTuple):
    """How a cycle senses in a chart state (one per state, looked up on state changes)."""

    track_drift: bool  # the bias may track drift (while the detector sees no contact)
    detect: bool  # the detector reads the contact force
    track_grasp: bool  # the grasp's mean wrench is taken, for the object's centre of mass


_SENSING: dict[ChartState, _Sensing] = {
    state: _Sensing(
        track_drift=state not in NO_DRIFT_TRACKING,
        detect=state not in BEFORE_LOAD_MODEL,
        track_grasp=state is ChartState.ACQUIRE,  # the gripper is commanded closed
    )
    for state in ChartState
}


class _Sensed(NamedTuple):
    """What the sensing stages made of one reading."""

    contact: ContactWrench | None  # None: the reading was not finite, nothing compensated
    rotation_base_sensor: np.ndarray  # (3, 3) the sensor's orientation, base frame
    flange_position_base_m: np.ndarray  # (3,) [m]

    @property
    def wrench_contact_sensor(self) -> np.ndarray:
        """(6,) [N, Nm] sensor frame; NaN when nothing was compensated."""
        return _NO_CONTACT_SENSOR if self.contact is None else self.contact.wrench_contact_sensor

    @property
    def force_contact_base_n(self) -> np.ndarray:
        """(3,) [N] base frame; NaN when nothing was compensated."""
        return _NO_FORCE_BASE if self.contact is None else self.contact.force_contact_base_n


@dataclass(frozen=True, slots=True)
class GraspEstimate:
    """The object's inertial parameters identified at the grasp (flange frame)."""

    mass_kg: float
    com_m: tuple[float, float, float]


def grasped_object_from_residual(
    mean_contact_sensor: np.ndarray,
    gravity_dir_sensor: np.ndarray,
    mass_kg: float,
    com_prior_m: np.ndarray,
) -> GraspEstimate:
    """The object's centre of mass from the wrench it adds at rest, with one orientation.

    With the gripper-only model the compensated "contact" at rest is minus the object's
    gravity wrench: force ``-m g`` and torque ``-(c x m g)``. One orientation observes the
    components of ``c`` perpendicular to gravity (``c_perp = F x tau / |F|^2``); the
    component along gravity is taken from ``com_prior_m`` (the point between the fingertips).
    It does not matter while the object keeps that orientation, as it does when presented
    gripper-down.
    """
    force = -np.asarray(mean_contact_sensor[:3], float)  # the object's weight, sensor frame
    torque = -np.asarray(mean_contact_sensor[3:], float)
    f2 = float(force @ force)
    g = np.asarray(gravity_dir_sensor, float) / np.linalg.norm(gravity_dir_sensor)
    c_perp = np.cross(force, torque) / f2 if f2 > 1e-6 else np.zeros(3)
    c_perp = c_perp - float(c_perp @ g) * g
    com = c_perp + float(np.asarray(com_prior_m) @ g) * g
    com = np.clip(com, -0.3, 0.3)
    return GraspEstimate(float(mass_kg), (float(com[0]), float(com[1]), float(com[2])))


_NOTHING_SENSED = _Sensed(None, _IDENTITY3, _NO_FORCE_BASE)


class HandoverLoop:
    """One handover's controller side, driven one cycle at a time.

    ``tool``: the gripper's identified inertial parameters (from ``handover calibrate`` on a
    real arm). ``orientation_base``: the flange orientation (3x3, base frame) used for every
    motion goal; ``limits``: joint speed limits near people. ``compensator``: where the
    contact wrench comes from (default: a :class:`~robot.compensation.WristCompensator` with
    a zero bias and ``compensation``'s settings, re-zeroed at rest after the start-up cycles,
    :meth:`zero_sensor`). What the compensation learns about the arm (the sensor's mounting
    tilt at the grasp, the start-up route map) it learns only into a ``WristCompensator``.
    ``route_m``: the flange positions (base frame) of the route's two ends, home and the
    handover pose, for the start-up route map (:meth:`map_route`, with
    ``compensation.route_map``).
    """

    def __init__(
        self,
        backend: Backend,
        model: UR5eModel,
        controller: HandoverController,
        detector: GestureDetector,
        tool: InertialParams,
        orientation_base: np.ndarray,
        limits: MotionLimits,
        tcp_offset_m: float = 0.15,
        compensator: Compensator | None = None,
        compensation: CompensationSettings | None = None,
        route_m: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None,
        probe: CycleProbe | None = None,
    ) -> None:
        self.backend = backend
        self.model = model
        self.controller = controller
        self.detector = detector
        self.tool = tool
        self.probe = probe
        self.planner = MotionPlanner(model, np.asarray(orientation_base, float))
        self._cycles = 0  # cycles run (start-up cycles included): the planner's clock
        self._waiting: GoalKey | None = None  # a move whose goal is being solved
        self._waiting_held = False  # ... and a Hold came after it: start it held
        #: The last decision's sensing requests (and its cycle's sensor orientation), applied
        #: at the start of the next cycle.
        self._requests: tuple[ControllerOutputs, np.ndarray, np.ndarray] | None = None
        self._prepared_goals: tuple[tuple[float, float, float], ...] = ()
        self._prepared_seed: np.ndarray | None = None
        state = backend.read()
        if compensator is None:
            compensator = WristCompensator(model, np.zeros(6), tool, compensation)
        self.compensator = compensator
        #: The compensator the loop teaches what it learns of the arm (None: it learns nothing).
        self._learning = compensator if isinstance(compensator, WristCompensator) else None
        self.route_m = route_m
        #: The start-up runs :meth:`map_route` (the compensation's ``route_map`` setting).
        self.maps_route = bool(
            self._learning is not None and self._learning.settings.route_map and route_m
        )
        self.held = HeldMassEstimator(
            tool.mass_kg, gripper_mass_kg=tool.mass_kg, time_constant_s=HELD_MASS_TAU_S
        )
        controller.match_held_mass_filter(self.held.gain)
        self.accel = JointAccelerationEstimator(dt_s=backend.period_s)
        self.trajectory = JointTrajectory(
            state.q_rad,
            limits,
            dt_s=backend.period_s,
            q_min_rad=model.q_min_rad,
            q_max_rad=model.q_max_rad,
        )
        self._data = model.model.createData()
        self._flange = model.flange_frame_id
        frames = model.model.frames
        sensor, flange = frames[model.sensor_frame_id], frames[model.flange_frame_id]
        #: The sensor sits at the flange (UR5e: built in): the compensator's pose is the flange's.
        self._sensor_is_flange = sensor.parentJoint == flange.parentJoint and bool(
            sensor.placement.isApprox(flange.placement, 1e-12)
        )
        self._com_prior = np.array([0.0, 0.0, tcp_offset_m])
        self._gravity_dir_base = np.array([0.0, 0.0, -1.0])
        self._q_cmd = state.q_rad  # read-only (RobotState): shared, never written
        self._gripper_cmd: bool | None = None  # the last gripper command sent (None: none yet)
        #: The chart's state after the last cycle's decision, and how it has the next cycle sense.
        self._chart_state = ChartState.IDLE
        self._sensing = _SENSING[ChartState.IDLE]
        self._observed = False  # observe() has run (the zeroing note is logged once)
        # Mean compensated wrench over the last grasp settle (gripper-only model), for the COM.
        self._grasp_mean = np.zeros(6)
        #: The last 0.1 s of that wrench's force (the object held by then), for the weight's
        #: direction and noise (the mounting tilt).
        self._grasp_recent: deque[np.ndarray] = deque(maxlen=GRASP_RECENT_CYCLES)
        self._grasp_n = 0
        self.grasp: GraspEstimate | None = None
        self.last_outputs: ControllerOutputs | None = None
        # The last decision's inputs and reading (stop_on_arm).
        self._last_inputs: ControllerInputs | None = None
        self._last_read: tuple[RobotState, _Sensed] | None = None

    # -- the cycle -------------------------------------------------------------------------------
    def cycle(self, cycle_overrun: bool = False, truth: TruthSource | None = None) -> CycleRecord:
        """Run one control cycle and return what it saw and did (for the recorder).

        ``cycle_overrun``: the previous cycle missed its deadline. ``truth``: the simulated
        world's ground truth at this cycle's time, for the record only."""
        probe = self.probe
        if probe is not None:
            probe.begin()
        state = self.backend.read()
        t0 = time.perf_counter_ns()
        c0 = time.thread_time_ns()
        if probe is not None:
            probe.mark("read")
        t = state.t_s
        sensing = self._sensing
        sensed = _NOTHING_SENSED  # until compensated (an exception before: nothing)
        events: tuple[GestureEvent, ...] = ()
        probabilities: dict[str, float] | None = None
        requests, self._requests = self._requests, None
        try:
            if requests is not None:  # the last decision's: before this reading is compensated
                self._apply_sensing_requests(*requests)
            sensed = self._compensate(state, sensing.track_drift)
            if sensed.contact is not None:
                self._estimate_load(sensed.contact, sensing.track_grasp)
                if probe is not None:
                    probe.mark("compensate")
                if sensing.detect:
                    events, probabilities = self._detect(t, sensed.contact.wrench_contact_sensor)
            if probe is not None:
                probe.mark("detect")
            outputs = self._decide(state, sensed, events, cycle_overrun)
            if outputs.rezero_bias or outputs.load_changed is not None:
                self._requests = (outputs, sensed.rotation_base_sensor, state.q_rad)
        except Exception as exc:  # any failure: fault, hold the object, brake
            outputs = self._fail(t, f"{type(exc).__name__}: {exc}")
        if probe is not None:
            probe.mark("decide")
        # The cycles that already send a chart event, classify or reconfigure the sensing
        # take no planning step.
        quiet = not (outputs.events_sent or probabilities is not None or requests is not None)
        moved = not self.trajectory.done
        outputs, planned = self._move(t, outputs, quiet)
        moved = moved or not self.trajectory.done
        if probe is not None:
            probe.mark("plan")
        self._command(self._q_cmd, outputs.gripper_cmd_closed)
        if probe is not None:
            probe.mark("command")
        compute_us = (time.perf_counter_ns() - t0) / 1000.0
        compute_cpu_us = (time.thread_time_ns() - c0) / 1000.0
        self.last_outputs = outputs
        changed = self._note_state(outputs.state)
        self._cycles += 1
        record = self._record(
            state,
            sensed,
            compute_us,
            compute_cpu_us,
            chart_state=changed,
            probabilities=probabilities,
            events=events,
            gate=outputs.gate.as_dict() if outputs.gate is not None else None,
            truth=truth(t) if truth is not None else None,
        )
        if probe is not None:
            probe.mark("record")
            probe.end(record, outputs, moved, planned)
        return record

    def request_stop(self, reason: str) -> None:
        """Stop safely, for ``reason`` (kept in the summary's ``stop_reason``): the one entry
        point for every stop (a signal, the real arm's protective stop, an operator). The
        controller's next decision takes the chart to ``stopped`` from any operating state:
        the arm brakes on a Ruckig stop and holds, the gripper command stays (closed on a
        held object, open in a release already under way). Only sets a flag: safe to call
        from a signal handler or between cycles."""
        self.controller.request_stop(reason)

    def stop_on_arm(self, reason: str) -> CycleRecord | None:
        """The arm's own controller has stopped it (a protective or emergency stop, a stopped
        program): the chart takes the safe stop for ``reason`` in one more decision, a period
        after the last cycle, on that cycle's reading, and nothing is commanded (the arm holds
        where its controller stopped it; the gripper command stays as it was). Returns that
        decision's record (for the tracker and the log), or None when no cycle has run."""
        inputs, last = self._last_inputs, self._last_read
        if inputs is None or last is None:
            return None
        state, sensed = last
        t = inputs.t_s + self.backend.period_s
        self.controller.request_stop(reason)
        outputs = self.controller.step(inputs._replace(t_s=t, events=(), cycle_overrun=False))
        self.last_outputs = outputs
        return self._record(
            dataclasses.replace(state, t_s=t),
            sensed,
            0.0,
            0.0,
            chart_state=self._note_state(outputs.state),
            notes=[f"stopped by the arm's controller: {reason}"],
        )

    def observe(self) -> CycleRecord:
        """A start-up cycle without the controller, to zero the sensor at rest: read,
        compensate (no drift tracking), feed the detector, hold the arm where it is, record.
        Recorded like any cycle, so a replay can zero the sensor again from the same readings;
        the detector's findings on the un-zeroed signal are not (it restarts after zeroing)."""
        state = self.backend.read()
        t0 = time.perf_counter_ns()
        c0 = time.thread_time_ns()
        sensed = self._compensate(state, track_drift=False)
        classified = False
        if sensed.contact is not None:
            classified = (
                self._detect(state.t_s, sensed.contact.wrench_contact_sensor)[1] is not None
            )
        self._plan_ahead(quiet=not classified)
        self._command(self._q_cmd, None)
        self._cycles += 1
        noted, self._observed = self._observed, True
        return self._record(
            state,
            sensed,
            (time.perf_counter_ns() - t0) / 1000.0,
            (time.thread_time_ns() - c0) / 1000.0,
            notes=[] if noted else ["zeroing the wrist sensor at rest"],
        )

    def zero_sensor(self) -> None:
        """End the start-up zeroing: fold the observed cycles' mean residual into the bias and
        restart the detector on the zeroed signal, from zero contact. Raises RobotError when
        no finite reading was observed."""
        self.compensator.rezero()
        self.detector.reset(baseline_n=NO_CONTACT_N)

    def map_route(self, settle_s: float = 0.3) -> Iterator[CycleRecord]:
        """A start-up with nothing held, after :meth:`zero_sensor`: move along the route (home
        to the handover pose and back, at the motion limits) learning its map (the
        compensation's ``route_map``), then hold still ``settle_s`` [s] and re-zero the bias
        under the new model. The far end's joints come from the planner (solved ahead from
        the rest joints, or one step per cycle while the arm rests here). Yields each
        cycle's record after commanding it (the caller syncs, as for :meth:`observe`).
        Needs ``route_m`` and a ``WristCompensator``."""
        learning = self._learning
        if self.route_m is None or learning is None:
            raise RobotError("map_route needs the route's ends (route_m) and a WristCompensator")
        q_home = self._q_cmd
        key = goal_key(self.route_m[1], q_home)
        if not self.planner.ready(key, self._cycles):
            self.planner.request(key)
        while not self.planner.ready(key, self._cycles):
            self.planner.work(self._cycles)
            yield self._route_cycle(None, [])
        learner = RouteMapLearner(np.array(q_home), self.planner.take(key, self._cycles))
        notes = ["mapping the route with nothing held"]
        for goal in (learner.q_to_rad, np.array(q_home)):
            self.trajectory.set_target(goal)
            while not self.trajectory.done:
                yield self._route_cycle(learner, notes)
                notes = []
        learning.set_route_map(learner.fit(learning.bias))
        for _ in range(int(round(settle_s / self.backend.period_s))):
            yield self._route_cycle(None, [])
        learning.rezero()

    def _route_cycle(self, learner: RouteMapLearner | None, notes: list[str]) -> CycleRecord:
        """One cycle of :meth:`map_route`: read, compensate, feed the learner, step the
        motion, command, record."""
        state = self.backend.read()
        sensed = self._compensate(state, track_drift=False)
        if learner is not None and sensed.contact is not None and self._learning is not None:
            learner.add(state.q_rad, state.wrench_sensor, self._learning.last_load_wrench)
        self._q_cmd = self.trajectory.step().q_rad  # read-only (JointSample)
        self._command(self._q_cmd, None)
        self._cycles += 1
        return self._record(state, sensed, 0.0, 0.0, notes=notes)

    # -- 2. compensate ---------------------------------------------------------------------------
    def _compensate(self, state: RobotState, track_drift: bool) -> _Sensed:
        """The contact wrench of this reading (None when the reading is not finite) and the
        sensor's pose, from the compensator's kinematics when it sits at the flange."""
        ddq = self.accel.update(state.dq_rad_s)
        raw = state.wrench_sensor
        contact = None
        if math.isfinite(sum(raw.tolist())):  # False for any NaN or inf
            free = track_drift and not self.detector.in_contact
            contact = self.compensator.update(
                state.q_rad, state.dq_rad_s, ddq, raw, contact_free=free
            )
            if self._sensor_is_flange:
                compensator = self.compensator
                return _Sensed(
                    contact, compensator.rotation_base_sensor, compensator.sensor_position_base_m
                )
        pin.framesForwardKinematics(self.model.model, self._data, state.q_rad)
        placement = self._data.oMf[self._flange]
        return _Sensed(contact, np.array(placement.rotation), np.array(placement.translation))

    # -- 3. estimate the held load ---------------------------------------------------------------
    def _estimate_load(self, contact: ContactWrench, track_grasp: bool) -> None:
        """The held mass from this cycle's upward contact force; while acquiring, the running
        mean (over ~0.2 s) of the compensated wrench, from which :meth:`_apply_sensing_requests`
        identifies the object's centre of mass."""
        self.held.update(contact.force_contact_base_n)
        if track_grasp:
            self._grasp_n = min(self._grasp_n + 1, 100)
            self._grasp_mean += (contact.wrench_contact_sensor - self._grasp_mean) / self._grasp_n
            self._grasp_recent.append(contact.wrench_contact_sensor[:3])
        elif self._grasp_n:
            self._grasp_mean[:] = 0.0
            self._grasp_recent.clear()
            self._grasp_n = 0

    # -- 4. detect -------------------------------------------------------------------------------
    def _detect(
        self, t: float, contact_sensor: np.ndarray
    ) -> tuple[tuple[GestureEvent, ...], dict[str, float] | None]:
        """Push the contact force; return the events and, on a classifier hop, the
        probabilities."""
        window_before = self.detector.last_window_t_s
        events = self.detector.push(t, contact_sensor[:3])
        if self.detector.last_window_t_s == window_before:
            return events, None
        p = self.detector.last_probabilities
        return events, {label: float(p[i]) for i, label in enumerate(LABELS)}

    # -- 5. decide -------------------------------------------------------------------------------
    def _decide(
        self,
        state: RobotState,
        sensed: _Sensed,
        events: tuple[GestureEvent, ...],
        cycle_overrun: bool,
    ) -> ControllerOutputs:
        """The controller's step on this cycle's readings and estimates."""
        inputs = ControllerInputs(
            t_s=state.t_s,
            wrench_raw_sensor=state.wrench_sensor,
            force_contact_base_n=sensed.force_contact_base_n,
            held_mass_kg=self.held.object_mass_kg,
            gripper_is_closed=state.gripper is GripperState.CLOSED,
            gripper_is_open=state.gripper is GripperState.OPEN,
            motion_done=self.trajectory.done and self._waiting is None,
            flange_position_base_m=sensed.flange_position_base_m,
            events=events,
            active_gesture=self.detector.current,
            cycle_overrun=cycle_overrun,
        )
        self._last_inputs = inputs
        self._last_read = (state, sensed)
        return self.controller.step(inputs)

    def _apply_sensing_requests(
        self, outputs: ControllerOutputs, rotation: np.ndarray, q_rad: np.ndarray
    ) -> None:
        """Reconfigure the sensing side as a decision asks (the one place it changes during
        an episode), before the next reading: the object's load on (with its centre of mass
        from the grasp's mean wrench, ``rotation``: the decision cycle's sensor orientation,
        and the sensor's mounting tilt learned from the object's weight, the arm at rest at
        the decision cycle's ``q_rad``) or off, and a bias re-zero."""
        if outputs.load_changed == "with_object":
            mass = outputs.expected_mass_kg or 0.0
            gravity_sensor = rotation.T @ self._gravity_dir_base
            mean = self._learn_mounting(gravity_sensor, q_rad)
            self.grasp = grasped_object_from_residual(mean, gravity_sensor, mass, self._com_prior)
            obj = InertialParams.solid_cube(mass, self.grasp.com_m, OBJECT_CUBE_SIDE_M)
            load = self.tool.combined(obj)
            self.compensator.set_load(load)
            self.held.set_load_mass(load.mass_kg)
            self.detector.reset(baseline_n=NO_CONTACT_N)  # the new model: zero contact at rest
        elif outputs.load_changed == "gripper_only":
            self.compensator.set_load(self.tool)
            self.held.set_load_mass(self.tool.mass_kg)
        if outputs.rezero_bias:
            try:
                self.compensator.rezero()
            except RobotError:
                pass  # no readings under this load yet: keep the bias; the next re-zero will do

    def _learn_mounting(self, gravity_sensor: np.ndarray, q_rad: np.ndarray) -> np.ndarray:
        """With the compensation's ``mounting_tilt`` on, the sensor's tilt from the grasped
        object's weight (the grasp's recent "contact" force): the compensator models it from
        now on. Returns the grasp's mean wrench in the model's axes (for the centre of mass)."""
        mean = self._grasp_mean
        recent = self._grasp_recent
        learning = self._learning
        if learning is None or not learning.settings.mounting_tilt or len(recent) < 2:
            return mean
        forces = np.asarray(recent)
        std = float(np.sqrt(np.mean(np.var(forces, axis=0, ddof=1))))
        tilt = mounting_tilt(forces.mean(axis=0), gravity_sensor, std, len(forces))
        if tilt is None:
            return mean
        learning.set_mounting(tilt, q_rad)
        return np.concatenate((tilt @ mean[:3], tilt @ mean[3:]))

    # -- 6. move ---------------------------------------------------------------------------------
    def _move(
        self, t: float, outputs: ControllerOutputs, quiet: bool
    ) -> tuple[ControllerOutputs, bool]:
        """Apply this cycle's motion commands, start a move whose goal was solved on an
        earlier cycle, plan one step ahead when ``quiet``, then step the trajectory
        (``_q_cmd``). A failure faults the controller now; returns the outputs that stand (the
        fault's) and whether a planning step ran."""
        try:
            for motion in outputs.motions:
                self._apply(motion)
            self._start_solved_move()
        except Exception as exc:
            outputs = self._fail(t, f"{type(exc).__name__}: {exc}")
        planned = self._plan_ahead(quiet)
        try:
            self._q_cmd = self.trajectory.step().q_rad  # read-only (JointSample)
        except Exception as exc:  # Ruckig refused: the last command stands (the arm holds)
            outputs = self._fail(t, f"motion: {exc}")
        return outputs, planned

    def _apply(self, motion: MotionCommand) -> None:
        if isinstance(motion, MoveTo):
            # The joints commanded now seed the solve: a goal solved ahead from the same
            # rest joints is this very solve, done earlier.
            self._waiting = goal_key(motion.position_base_m, self._q_cmd)
            self._waiting_held = False
            if not self.planner.ready(self._waiting, self._cycles):
                self.planner.request(self._waiting)
        elif isinstance(motion, Hold):
            self._waiting_held = self._waiting is not None
            self.trajectory.hold()
        elif isinstance(motion, Resume):
            if self._waiting is not None:
                self._waiting_held = False
            self.trajectory.resume()
        elif isinstance(motion, Stop):
            self._waiting = None
            self.trajectory.stop()

    def _start_solved_move(self) -> None:
        """Start the waiting move once its goal was solved on an earlier cycle (the current
        motion, if any, goes on until then)."""
        key = self._waiting
        if key is None or not self.planner.ready(key, self._cycles):
            return
        self._waiting = None
        self.trajectory.set_target(self.planner.take(key, self._cycles))
        if self._waiting_held:
            self.trajectory.hold()

    def _plan_ahead(self, quiet: bool) -> bool:
        """Queue the goals the chart will need while the arm rests (seeded with the joints it
        rests at); on a quiet cycle take one planning step. True if a step ran."""
        if self._waiting is None and self.trajectory.done:
            goals, seed = self.controller.goals_ahead(), self._q_cmd
            # At rest the command is one read-only array: once its goals are queued, done.
            if goals is not self._prepared_goals or seed is not self._prepared_seed:
                self._prepared_goals, self._prepared_seed = goals, seed
                for goal in goals:
                    self.planner.prepare(goal_key(goal, seed))
        if not quiet or self.planner.idle:
            return False
        return self.planner.work(self._cycles)

    def _fail(self, t: float, reason: str) -> ControllerOutputs:
        """Fault the controller; brake the trajectory. The gripper command stays closed."""
        self._waiting = None
        try:
            self.trajectory.stop()
        except Exception:
            pass  # the last command stands: the servo holds the arm there
        self.controller.fault(t, reason)
        return self.controller.step(_inputs_after_fault(t))

    # -- 7. command ------------------------------------------------------------------------------
    def _command(self, q_cmd_rad: np.ndarray, gripper_closed: bool | None) -> None:
        """Send the joint target; send the gripper command (True: close) when it changes
        (None: none this cycle)."""
        self.backend.command_joints(q_cmd_rad)
        if gripper_closed is not None and gripper_closed != self._gripper_cmd:
            self.backend.set_gripper(gripper_closed)
            self._gripper_cmd = gripper_closed

    # -- 8. record -------------------------------------------------------------------------------
    def _note_state(self, state: ChartState) -> ChartState | None:
        """Keep the chart's state for the next cycle's sensing; return it if it changed."""
        if state is self._chart_state:
            return None
        self._chart_state = state
        self._sensing = _SENSING[state]
        return state

    def _record(
        self,
        state: RobotState,
        sensed: _Sensed,
        compute_us: float,
        compute_cpu_us: float,
        **fields: Any,
    ) -> CycleRecord:
        """This cycle's record. No copies: the state's and the command's arrays are read-only,
        the contact arrays are new every cycle (or the shared read-only NaN), and nothing
        writes into any of them later."""
        return CycleRecord(
            t_s=state.t_s,
            q_rad=state.q_rad,
            dq_rad_s=state.dq_rad_s,
            q_cmd_rad=self._q_cmd,
            wrench_raw_sensor=state.wrench_sensor,
            wrench_contact_sensor=sensed.wrench_contact_sensor,
            force_contact_base_n=sensed.force_contact_base_n,
            held_mass_kg=self.held.object_mass_kg,
            gripper=state.gripper.value,
            gripper_opening=state.gripper_opening,
            gripper_cmd_closed=bool(self._gripper_cmd),
            compute_us=compute_us,
            compute_cpu_us=compute_cpu_us,
            **fields,
        )


def _inputs_after_fault(t: float) -> ControllerInputs:
    """Inputs for the step that reports a fault raised outside the controller: the readings
    are not trusted (NaN), so nothing in them can open the gripper."""
    nan3 = np.full(3, np.nan)
    return ControllerInputs(
        t_s=t,
        wrench_raw_sensor=np.full(6, np.nan),
        force_contact_base_n=nan3,
        held_mass_kg=math.nan,
        gripper_is_closed=False,
        gripper_is_open=False,
        motion_done=False,
        flange_position_base_m=nan3,
    )


def rotation_from_rpy(rpy: tuple[float, float, float]) -> np.ndarray:
    """Rotation matrix (base frame) from roll, pitch, yaw [rad] (fixed-axis x, y, z)."""
    return np.asarray(pin.rpy.rpyToMatrix(*rpy))
