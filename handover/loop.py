"""The 500 Hz control loop: read -> compensate -> detect -> decide -> move -> command -> record.

:class:`HandoverLoop` wires one backend (simulated or real) to the controller stack. One call
of :meth:`HandoverLoop.cycle` is one control cycle; the caller then lets the backend wait for
the next period (``backend.sync()``), so the simulator's own step is outside the measured
compute. The loop sees only what a real arm gives (``Backend.read()``): it identifies the
object's mass and centre of mass when it grasps it and never reads the simulator's truth.

Safety: a non-finite reading skips compensation and detection and reaches the controller's
fault rules; an exception anywhere in the cycle faults the controller; in every fault the
gripper command stays closed and the arm brakes to a stop.
"""

from __future__ import annotations

import gc
import math
import time
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from behaviors.commands import Hold, MotionCommand, MoveTo, Resume, Stop
from behaviors.controller import ControllerInputs, ControllerOutputs, HandoverController
from handover.record.cycle import CycleRecord
from perception.detector import GestureDetector
from perception.gestures import LABELS, GestureEvent
from robot.backend import Backend, GripperState, RobotState
from robot.compensation import (
    CompensationSettings,
    JointAccelerationEstimator,
    WristCompensator,
    mounting_tilt,
)
from robot.errors import RobotError
from robot.identification import HeldMassEstimator
from robot.model import InertialParams, UR5eModel
from robot.motion import JointTrajectory, MotionLimits, solve_ik
from robot.route_map import RouteMapLearner

#: Time constant of the held-mass estimate [s]. The gate reads it every cycle, so its lag is
#: release latency: 10 ms lags a take about 10 ms less than the 20 ms before session 13, and
#: its noise (0.05 N, 5 g, from 0.15 N per sample; 20 ms: 0.03 N) stays far under the newton
#: a firm grip's own wobble shows before any take (docs/tuning.md, "Session 13").
HELD_MASS_TAU_S = 0.01
#: The compensated contact force at rest once the bias and the load are modelled [N].
NO_CONTACT_N = (0.0, 0.0, 0.0)
#: Cycles of the grasp's last readings the mounting tilt is learned from (0.1 s at 500 Hz).
GRASP_RECENT_CYCLES = 50
_IDENTITY3 = np.eye(3)
_IDENTITY3.setflags(write=False)
#: Controller states without bias drift tracking: a person is expected to touch the object,
#: or (acquire) the object's weight is on the sensor before the load model includes it. The
#: tracker would fold part of that weight into the bias (5 % of a 2 kg object over the
#: acquire's 0.4 s), the mass learned at acquire would be that much low, and the missing
#: weight would show as a lasting "contact" all through transport.
_NO_DRIFT_STATES = frozenset(
    {"acquire", "engaged", "grab_lapsed", "slipping", "releasing", "verify", "regrasp"}
)


@contextmanager
def frozen_heap() -> Iterator[None]:
    """Run the loop without full garbage collections of what existed before it.

    Python's cyclic collector runs its oldest generation over every tracked object: the set-up's
    modules, models and arrays, tens of milliseconds on this machine, and more just after the
    episode log's writer process was forked (each page the collector touches is copied). Such
    a pass lands in whichever control cycle allocates at that moment: cycles of 47-94 ms were
    measured with the log written (3 ms without), a stall that on the real arm misses the
    servo deadline and faults the controller. So everything that exists when the loop starts
    is frozen (``gc.freeze``, which only moves the collector's lists: no pass over the heap)
    and left out of every later collection; the objects the loop creates are still collected
    as usual. On exit they are unfrozen, so a process that runs many episodes (the tuner)
    frees each episode's garbage afterwards.
    """
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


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


def object_inertia(mass_kg: float, com_m: tuple[float, float, float]) -> InertialParams:
    """A plausible inertia for an identified object: a solid 8 cm cube of that mass.

    The static identification does not observe inertia; at the slow speeds used near people
    its rotational term is far below the sensor's noise (a 1 kg cube: 1e-3 kg m^2).
    """
    i = mass_kg * 0.08**2 / 6.0
    return InertialParams(mass_kg, com_m, (i, i, i, 0.0, 0.0, 0.0))


class HandoverLoop:
    """One handover's controller side, driven one cycle at a time.

    ``tool``: the gripper's identified inertial parameters (from ``handover calibrate`` on a
    real arm). ``orientation_base``: the flange orientation (3x3, base frame) used for every
    motion goal; ``limits``: joint speed limits near people. ``compensation``: the wrist
    compensation's settings (what it learns about the arm); ``route_m``: the flange
    positions (base frame) of the route's two ends, home and the handover pose, for the
    start-up route map (:meth:`map_route`, with ``compensation.route_map``).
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
        compensation: CompensationSettings | None = None,
        route_m: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None,
    ) -> None:
        self.backend = backend
        self.model = model
        self.controller = controller
        self.detector = detector
        self.tool = tool
        self._rotation_goal = np.asarray(orientation_base, float)
        state = backend.read()
        # Bias: zero until :meth:`observe` cycles at start-up let the caller re-zero at rest.
        self.compensator = WristCompensator(model, np.zeros(6), tool, compensation)
        self.route_m = route_m
        #: The start-up runs :meth:`map_route` (the compensation's ``route_map`` setting).
        self.maps_route = self.compensator.settings.route_map and route_m is not None
        #: The grasp teaches the compensator the sensor's tilt (``mounting_tilt``).
        self.learns_mounting = self.compensator.settings.mounting_tilt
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
        self._gravity_base = np.array([0.0, 0.0, -1.0])
        self._q_cmd = state.q_rad  # read-only (RobotState): shared, never written
        self._gripper_cmd: bool | None = None
        self._state = ""
        self._fault_pending: str | None = None
        self._observed = False  # observe() has run (the zeroing note is logged once)
        # Mean compensated wrench over the last grasp settle (gripper-only model), for the COM.
        self._grasp_mean = np.zeros(6)
        #: The last 0.1 s of that wrench's force (the object held by then), for the weight's
        #: direction and noise (the mounting tilt).
        self._grasp_recent: deque[np.ndarray] = deque(maxlen=GRASP_RECENT_CYCLES)
        self._grasp_n = 0
        self.grasp: GraspEstimate | None = None
        self.last_outputs: ControllerOutputs | None = None

    # -- the cycle -------------------------------------------------------------------------------
    def cycle(self, cycle_overrun: bool = False) -> CycleRecord:
        """Run one control cycle and return what it saw and did (for the recorder)."""
        state = self.backend.read()
        t0 = time.perf_counter_ns()
        c0 = time.thread_time_ns()
        t = state.t_s
        raw = np.asarray(state.wrench_sensor)
        events: tuple[GestureEvent, ...] = ()
        contact_sensor = np.zeros(6)
        force_base = np.zeros(3)
        rotation = _IDENTITY3
        probabilities: dict[str, float] | None = None
        try:
            ddq = self.accel.update(state.dq_rad_s)
            if math.isfinite(sum(raw.tolist())):  # False for any NaN or inf
                free = not self.detector.in_contact and self._state not in _NO_DRIFT_STATES
                contact = self.compensator.update(
                    state.q_rad, state.dq_rad_s, ddq, raw, contact_free=free
                )
            else:
                contact = None
            if contact is not None and self._sensor_is_flange:  # its forward kinematics did
                rotation = self.compensator.sensor_rotation_base
                flange_position = self.compensator.sensor_position_base_m
            else:
                pin.framesForwardKinematics(self.model.model, self._data, state.q_rad)
                placement = self._data.oMf[self._flange]
                rotation = np.array(placement.rotation)
                flange_position = np.array(placement.translation)
            if contact is not None:
                contact_sensor = contact.wrench_sensor
                force_base = contact.force_base_n
                self.held.update(force_base)
                if self._state not in ("", "idle", "acquire"):
                    # While grasping, the object's weight shows as "contact" until the load
                    # model includes it: the detector starts afresh once it does.
                    events, probabilities = self._detect(t, contact_sensor)
                self._track_grasp(contact_sensor)
            inputs = ControllerInputs(
                t_s=t,
                raw_wrench_sensor=raw,
                contact_force_base_n=force_base,
                held_mass_kg=self.held.object_mass_kg,
                gripper_closed=state.gripper is GripperState.CLOSED,
                gripper_open=state.gripper is GripperState.OPEN,
                motion_done=self.trajectory.done,
                flange_position_base_m=flange_position,
                events=events,
                active_gesture=self.detector.current,
                cycle_overrun=cycle_overrun,
            )
            if self._fault_pending is not None:
                self.controller.fault(t, self._fault_pending)
                self._fault_pending = None
            outputs = self.controller.step(inputs)
            self._apply(outputs, state.q_rad, rotation, t)
        except Exception as exc:  # any failure: fault, hold the object, brake
            outputs = self._fail(t, f"{type(exc).__name__}: {exc}")
        sample = self._step_motion(t)
        self.backend.command_joints(sample)
        if outputs.gripper_closed != self._gripper_cmd:
            self.backend.set_gripper(outputs.gripper_closed)
            self._gripper_cmd = outputs.gripper_closed
        compute_us = (time.perf_counter_ns() - t0) / 1000.0
        compute_cpu_us = (time.thread_time_ns() - c0) / 1000.0
        changed = outputs.state if outputs.state != self._state else None
        self._state = outputs.state
        self.last_outputs = outputs
        return self._record(
            state,
            raw,
            contact_sensor,
            force_base,
            gripper_cmd_closed=bool(outputs.gripper_closed),
            compute_us=compute_us,
            compute_cpu_us=compute_cpu_us,
            chart_state=changed,
            probabilities=probabilities,
            events=events,
            gate=outputs.gate.as_dict() if outputs.gate is not None else None,
        )

    def _record(
        self,
        state: RobotState,
        raw: np.ndarray,
        contact_sensor: np.ndarray,
        force_base: np.ndarray,
        **fields: Any,
    ) -> CycleRecord:
        """This cycle's record. No copies: the state's and the command's arrays are read-only,
        the contact arrays are new every cycle, and nothing writes into any of them later."""
        return CycleRecord(
            t_s=state.t_s,
            q_rad=state.q_rad,
            dq_rad_s=state.dq_rad_s,
            q_cmd_rad=self._q_cmd,
            wrench_raw_sensor=raw,
            wrench_contact_sensor=contact_sensor,
            force_contact_base_n=force_base,
            held_mass_kg=self.held.object_mass_kg,
            gripper=state.gripper.value,
            gripper_opening=state.gripper_opening,
            **fields,
        )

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

    # -- applying the controller's commands ------------------------------------------------------
    def _apply(
        self, outputs: ControllerOutputs, q_rad: np.ndarray, rotation: np.ndarray, t: float
    ) -> None:
        if outputs.load_changed == "with_object":
            mass = outputs.expected_mass_kg or 0.0
            gravity_sensor = rotation.T @ self._gravity_base
            mean = self._learn_mounting(gravity_sensor, q_rad)
            self.grasp = grasped_object_from_residual(mean, gravity_sensor, mass, self._com_prior)
            load = self.tool.combined(object_inertia(mass, self.grasp.com_m))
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
        for motion in outputs.motions:
            self._apply_motion(motion, q_rad)

    def _apply_motion(self, motion: MotionCommand, q_rad: np.ndarray) -> None:
        if isinstance(motion, MoveTo):
            target = pin.SE3(self._rotation_goal, np.asarray(motion.position_base_m, float))
            q_goal = solve_ik(self.model, target, self._q_cmd)
            self.trajectory.set_target(q_goal)
        elif isinstance(motion, Hold):
            self.trajectory.hold()
        elif isinstance(motion, Resume):
            self.trajectory.resume()
        elif isinstance(motion, Stop):
            self.trajectory.stop()

    def _step_motion(self, t: float) -> np.ndarray:
        try:
            sample = self.trajectory.step()
            self._q_cmd = sample.q_rad  # read-only (JointSample)
        except Exception as exc:  # Ruckig refused: keep the last command (the arm holds)
            self._fault_pending = f"motion: {exc}"
        return self._q_cmd

    def _fail(self, t: float, reason: str) -> ControllerOutputs:
        """Fault the controller; brake the trajectory. The gripper command stays closed."""
        try:
            self.trajectory.stop()
        except Exception:
            pass  # the last command stands: the servo holds the arm there
        self.controller.fault(t, reason)
        return self.controller.step(_inputs_after_fault(t))

    def _track_grasp(self, contact_sensor: np.ndarray) -> None:
        """Running mean (over ~0.2 s) of the compensated wrench while acquiring, gripper closed."""
        if self._state == "acquire" and self._gripper_cmd:
            self._grasp_n = min(self._grasp_n + 1, 100)
            self._grasp_mean += (contact_sensor - self._grasp_mean) / self._grasp_n
            self._grasp_recent.append(contact_sensor[:3])
        elif self._grasp_n:
            self._grasp_mean[:] = 0.0
            self._grasp_recent.clear()
            self._grasp_n = 0

    def _learn_mounting(self, gravity_sensor: np.ndarray, q_rad: np.ndarray) -> np.ndarray:
        """With ``mounting_tilt`` on, the sensor's tilt from the grasped object's weight (the
        grasp's mean "contact"): the compensator models it from now on. Returns the grasp's
        mean wrench in the model's axes (for the centre of mass)."""
        mean = self._grasp_mean
        recent = self._grasp_recent
        if not self.learns_mounting or len(recent) < 2:
            return mean
        forces = np.asarray(recent)
        std = float(np.sqrt(np.mean(np.var(forces, axis=0, ddof=1))))
        tilt = mounting_tilt(forces.mean(axis=0), gravity_sensor, std, len(forces))
        if tilt is None:
            return mean
        self.compensator.set_mounting(tilt, q_rad)
        return np.concatenate((tilt @ mean[:3], tilt @ mean[3:]))

    def map_route(self, settle_s: float = 0.3) -> Iterator[CycleRecord]:
        """Start-up with nothing held: move along the route (home to the handover pose and
        back, at the motion limits), learn its map, then hold still ``settle_s`` and re-zero
        the bias under the new model. Yields each cycle's record after commanding it (the caller
        syncs, as for :meth:`observe`). Needs ``route_m``."""
        if self.route_m is None:
            raise RobotError("map_route needs the route's ends (route_m)")
        q_home = np.array(self.backend.read().q_rad)
        target = pin.SE3(self._rotation_goal, np.asarray(self.route_m[1], float))
        learner = RouteMapLearner(q_home, solve_ik(self.model, target, q_home))
        note = ["mapping the route with nothing held"]
        for goal in (learner.q_to_rad, q_home):
            self.trajectory.set_target(goal)
            while not self.trajectory.done:
                yield self._route_cycle(learner, note)
                note = []
        self.compensator.set_route_map(learner.fit(self.compensator.bias))
        for _ in range(int(round(settle_s / self.backend.period_s))):
            yield self._route_cycle(None, [])
        self.compensator.rezero()

    def _route_cycle(self, learner: RouteMapLearner | None, notes: list[str]) -> CycleRecord:
        """One cycle of :meth:`map_route`: compensate, feed the learner, step the motion."""
        state = self.backend.read()
        raw = np.asarray(state.wrench_sensor)
        ddq = self.accel.update(state.dq_rad_s)
        contact_sensor = np.full(6, np.nan)
        force_base = np.full(3, np.nan)
        if math.isfinite(sum(raw.tolist())):
            contact = self.compensator.update(state.q_rad, state.dq_rad_s, ddq, raw)
            contact_sensor, force_base = contact.wrench_sensor, contact.force_base_n
            if learner is not None:
                learner.add(state.q_rad, raw, self.compensator.last_load_wrench)
        self._q_cmd = self.trajectory.step().q_rad
        self.backend.command_joints(self._q_cmd)
        return self._record(
            state,
            raw,
            contact_sensor,
            force_base,
            gripper_cmd_closed=False,
            compute_us=0.0,
            notes=notes,
        )

    def observe(self) -> CycleRecord:
        """A cycle without the controller (sensor zeroing at start-up): compensate, feed the
        detector, hold the arm where it is. Recorded like any cycle, so a replay can zero the
        sensor again from the same readings."""
        state = self.backend.read()
        t0 = time.perf_counter_ns()
        raw = np.asarray(state.wrench_sensor)
        ddq = self.accel.update(state.dq_rad_s)
        contact_sensor = np.full(6, np.nan)
        force_base = np.full(3, np.nan)
        if np.all(np.isfinite(raw)):
            contact = self.compensator.update(state.q_rad, state.dq_rad_s, ddq, raw)
            contact_sensor, force_base = contact.wrench_sensor, contact.force_base_n
            self.detector.push(state.t_s, contact_sensor[:3])
        self.backend.command_joints(self._q_cmd)
        noted, self._observed = self._observed, True
        return self._record(
            state,
            raw,
            contact_sensor,
            force_base,
            gripper_cmd_closed=False,
            compute_us=(time.perf_counter_ns() - t0) / 1000.0,
            notes=[] if noted else ["zeroing the wrist sensor at rest"],
        )


def _inputs_after_fault(t: float) -> ControllerInputs:
    """Inputs for the step that reports a fault raised outside the controller: the readings
    are not trusted (NaN), so nothing in them can open the gripper."""
    nan3 = np.full(3, np.nan)
    return ControllerInputs(
        t_s=t,
        raw_wrench_sensor=np.full(6, np.nan),
        contact_force_base_n=nan3,
        held_mass_kg=math.nan,
        gripper_closed=False,
        gripper_open=False,
        motion_done=False,
        flange_position_base_m=nan3,
    )


def rotation_from_rpy(rpy: tuple[float, float, float]) -> np.ndarray:
    """Rotation matrix (base frame) from roll, pitch, yaw [rad] (fixed-axis x, y, z)."""
    return np.asarray(pin.rpy.rpyToMatrix(*rpy))


def gesture_event_dict(event: GestureEvent) -> dict[str, object]:
    """A gesture event as the JSON summary lists it."""
    return {
        "t": round(event.t_s, 4),
        "kind": event.kind,
        "gesture": event.gesture.value,
        "confidence": round(float(event.confidence), 3),
        "revision": event.revision,
    }
