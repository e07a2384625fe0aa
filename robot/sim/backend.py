"""The simulated UR5e behind the :class:`robot.backend.Backend` protocol.

:class:`SimUR5e` ties together the arm dynamics (:mod:`robot.sim.arm`), the wrist sensor
(:mod:`robot.sim.sensor`), the gripper (:mod:`robot.sim.gripper`) and the object the robot
hands over. It owns the ground truth (:class:`SimTruth`): the object's true inertial
parameters, the sensor's true bias, whether the object is attached, held by a person,
handed over or dropped. Controllers see only :meth:`SimUR5e.read`; the application's world
(the simulated person) acts through :meth:`apply_contact` and :meth:`set_person_holding`,
and judges an episode by reading ``truth``.

The sensor reports the wrench the flange applies, through the sensor, to everything
mounted after it (gripper + attached object): the wrench needed to move those bodies along
the arm's *actual* motion against gravity, minus the external contact wrench on them.

With ``params.sensor.errors == "realistic"`` (the default) the simulator's truth is not the
controller's model: an error model (:mod:`robot.sim.errors`) drawn per episode from a child
of the generator makes the true tool and object differ from the nominal ones handed in, adds
the cable's pose-dependent wrench, the structure's vibration and the arm's ringing, and
passes the wrench through the sensor's rotated mounting, low-pass and latency before the
sensor's bias, drift and noise. ``"ideal"`` leaves all of that out: the readings are then
those of the model with bias, drift and noise only, bit for bit (the error model's generator
is spawned after the sensor's and the gripper's, so theirs are the same in both modes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pinocchio as pin

from robot.backend import BackendContext, GripperState, RobotState
from robot.errors import BackendError, ParameterError
from robot.model import GRAVITY_M_S2, ROBOTIQ_2F85, InertialParams, UR5eModel
from robot.sim.arm import ArmDynamics
from robot.sim.errors import SensorErrorModel
from robot.sim.gripper import Gripper
from robot.sim.params import SimParams
from robot.sim.sensor import WristSensor

ContactBody = Literal["object", "gripper"]


@dataclass
class SimTruth:
    """Ground truth of an episode; only robot/sim writes it, only judges read it."""

    payload: InertialParams  # the object's true inertial parameters (flange frame)
    tool: InertialParams  # the gripper's true inertial parameters (flange frame)
    sensor: WristSensor = field(repr=False)  # holds the true bias and drift
    errors: SensorErrorModel | None = field(default=None, repr=False)  # None: "ideal"
    object_between_fingers: bool = True  # the object sits in the gripper (held or not)
    object_attached: bool = False  # the closed fingers hold it: it loads the sensor
    person_holding: bool = False  # a person has hold of the object
    object_taken: bool = False  # released while the person held it: handed over
    object_dropped: bool = False  # released while nobody held it: it fell
    #: The rigid-body wrench through the sensor (true bodies, true motion, contact), in the
    #: model's sensor frame, before the error model's additions and the sensor's errors.
    wrench_true_sensor: np.ndarray = field(default_factory=lambda: np.zeros(6))
    contact_wrench_sensor: np.ndarray = field(default_factory=lambda: np.zeros(6))
    t_s: float = 0.0  # sim time of the last sample [s]

    @property
    def bias_sensor(self) -> np.ndarray:
        """The sensor's current true offset [N, Nm] (sensor frame): episode bias + drift +
        active bias jumps."""
        return self.sensor.current_bias_sensor(self.t_s)


def _wrench_about_sensor(forces_n: list[list[float]], points_m: list[list[float]]) -> np.ndarray:
    """The wrench [N, Nm] (6,) of forces (K, 3) at points (K, 3) about the sensor origin.

    Plain floats: a person's few contact points change every cycle of a contact, and numpy's
    per-call overhead (``np.cross`` alone ~80 us in numpy 2) dwarfs the arithmetic.
    """
    fx = fy = fz = tx = ty = tz = 0.0
    for (px, py, pz), (ax, ay, az) in zip(points_m, forces_n, strict=True):
        fx += ax
        fy += ay
        fz += az
        tx += py * az - pz * ay
        ty += pz * ax - px * az
        tz += px * ay - py * ax
    return np.array([fx, fy, fz, tx, ty, tz])


class SimUR5e(BackendContext):
    """A deterministic 500 Hz UR5e with wrist sensor, gripper and a payload to hand over."""

    def __init__(
        self,
        params: SimParams,
        payload: InertialParams,
        rng: np.random.Generator,
        q0_rad: np.ndarray,
        tool: InertialParams = ROBOTIQ_2F85,
        tcp_offset_m: float = 0.15,
    ) -> None:
        if not isinstance(params, SimParams):
            raise ParameterError("params", params, "must be a SimParams")
        if not isinstance(payload, InertialParams):
            raise ParameterError("payload", payload, "must be an InertialParams")
        if not isinstance(rng, np.random.Generator):
            raise ParameterError("rng", rng, "must be a numpy.random.Generator")
        self.params = params
        self.period_s = params.arm.period_s
        sensor_rng, gripper_rng = rng.spawn(2)
        #: The error model (ground truth), or None with ``errors = "ideal"``.
        self._errors: SensorErrorModel | None = None
        if params.sensor.errors == "realistic":
            (errors_rng,) = rng.spawn(1)  # after the two above: theirs stay the same
            self._errors = SensorErrorModel.draw(params.error_ranges, errors_rng, self.period_s)
            tool = self._errors.tool.apply(tool)
            payload = self._errors.object_shape.apply(payload)
        self.model = UR5eModel(tool=tool, tcp_offset_m=tcp_offset_m)
        self._models = {False: self.model.model, True: self.model.with_load(payload).model}
        flange = self.model.model.frames[self.model.flange_frame_id].placement
        self._flange_in_joint6 = flange
        # The sensor's view: a copy of the arm whose last body is only what hangs after the
        # sensor, with joint 6's frame moved out to the flange. That is the same kinematics
        # because the flange is a pure shift along joint 6's axis (DH a6 = alpha6 = 0), and
        # then rnea's joint-6 wrench (data.f[6]) is the sensor's wrench in the sensor frame.
        if not (
            np.allclose(flange.rotation, np.eye(3)) and np.allclose(flange.translation[:2], 0.0)
        ):
            raise BackendError("the flange is not a shift along joint 6's axis")
        self._sensor_models: dict[bool, pin.Model] = {}
        for attached, load in ((False, tool), (True, tool.combined(payload))):
            m = self.model.model.copy()
            m.jointPlacements[6] = m.jointPlacements[6] * flange
            m.inertias[6] = load.to_pin()
            self._sensor_models[attached] = m
        self._sensor_data = {k: m.createData() for k, m in self._sensor_models.items()}
        # ``data.f[6]`` is a reference into rnea's joint wrenches, not a copy: kept, it reads
        # each new sample without an indexing call per cycle (speed).
        self._sensor_forces = {k: d.f[6] for k, d in self._sensor_data.items()}
        # The same for the flange's acceleration (rnea's, gravity included, flange frame) and
        # pose (forward kinematics'), which the error model's vibration needs.
        self._sensor_accels = {k: d.a_gf[6] for k, d in self._sensor_data.items()}
        self._sensor_poses = {k: d.oMi[6] for k, d in self._sensor_data.items()}
        self._accel_ddq: np.ndarray | None = None  # the ddq the last flange motion was for
        self._flange_key = b""  # its q and ddq, bit for bit
        self._flange: tuple[tuple[float, float, float], list] = ((0.0, 0.0, 0.0), [])
        self._contact_force: list[float] = [0.0, 0.0, 0.0]  # true contact force, sensor frame
        self._settled: np.ndarray | None = None  # the error model's fixed-point output
        #: Holding still without contact, once the error model has settled on a fixed point
        #: its output is reused instead of recomputed (speed; a test checks it changes
        #: nothing).
        self.skip_settled_errors = True
        self._sensor_now = (
            self._sensor_models[False],
            self._sensor_data[False],
            self._sensor_forces[False],
        )
        self._arm = ArmDynamics(self.model, params.arm, q0_rad)
        self._sensor = WristSensor(params.sensor, sensor_rng, self.period_s)
        self._gripper = Gripper(params.gripper, gripper_rng)
        self.truth = SimTruth(payload=payload, tool=tool, sensor=self._sensor, errors=self._errors)
        self._contact = {"object": np.zeros(6), "gripper": np.zeros(6)}
        self._fext_sensor: pin.StdVec_Force | None = None
        self._fext_sensor_joint6 = pin.Force.Zero()  # a reference into _fext_sensor once made
        self._wrench_sensor_force = pin.Force.Zero()  # the contact wrench, rewritten in place
        self._steps = 0
        #: (data, q, dq, ddq) of the last rnea without contact, by identity.
        self._rnea_inputs: tuple[pin.Data, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._closed = False
        self._t_s = 0.0
        self._reading = self._measure()
        self._state: RobotState | None = None

    # --- Backend protocol -------------------------------------------------------------

    def read(self) -> RobotState:
        """Actual joints, the raw wrist reading (sensor frame) and the gripper, now."""
        if self._state is None:
            # The arrays are read-only and never written again: no copies needed.
            self._state = RobotState.unchecked(
                self._t_s,
                self._arm.q_rad,
                self._arm.dq_rad_s,
                self._reading,
                self._gripper.state,
                self._gripper.opening,
            )
        return self._state

    def command_joints(self, q_target_rad: np.ndarray) -> None:
        """Servo towards ``q_target_rad`` [rad] (6,) from the next period on."""
        q = np.asarray(q_target_rad, dtype=float)
        # The sum of six angles is finite only if every angle is (NaN and inf propagate; a
        # sum overflowing from finite angles would be far outside the joint range anyway).
        # Summing the Python floats is cheaper than isfinite().all() or a BLAS dot.
        if q.shape != (6,) or not math.isfinite(sum(q.tolist())):
            raise ParameterError("q_target_rad", q_target_rad, "expected 6 finite angles")
        if self._closed:
            raise BackendError("the simulated UR5e is closed")
        self._arm.command(q)

    def set_gripper(self, closed: bool) -> None:
        """Close (True) or open (False) the fingers after the gripper's delay."""
        self._check_open()
        self._gripper.command(bool(closed), self._t_s)

    def sync(self) -> None:
        """Integrate one period (2 ms) and take one sensor sample."""
        if self._closed:  # _check_open() inline: one call less per cycle
            raise BackendError("the simulated UR5e is closed")
        self._arm.step()
        self._steps += 1
        self._t_s = self._steps * self.period_s
        event = self._gripper.step(self._t_s)
        if event is GripperState.CLOSED and self.truth.object_between_fingers:
            self._set_attached(True)
        elif event is GripperState.OPEN and self.truth.object_attached:
            self._release()
        self._reading = self._measure()
        self._state = None

    def close(self) -> None:
        """Stop the simulation; the gripper stays as it is (never opened on close)."""
        self._closed = True

    # --- the world's handles ----------------------------------------------------------

    def apply_contact(
        self, forces_sensor_n: np.ndarray, points_sensor_m: np.ndarray, on: ContactBody = "object"
    ) -> None:
        """External forces [N] (K, 3) at points [m] (K, 3), both in the sensor frame, acting on
        the object or the gripper until replaced or cleared. Forces on the object reach the
        arm and sensor only while the object is attached."""
        forces = np.asarray(forces_sensor_n, dtype=float)
        points = np.asarray(points_sensor_m, dtype=float)
        # np.atleast_2d's reshape without its call overhead (this runs every contact cycle).
        if forces.ndim < 2:
            forces = forces.reshape(1, -1)
        if points.ndim < 2:
            points = points.reshape(1, -1)
        if forces.ndim != 2 or forces.shape[1:] != (3,) or forces.shape != points.shape:
            raise ParameterError(
                "forces_sensor_n", forces_sensor_n, "need finite (K, 3) forces and points"
            )
        forces_list, points_list = forces.tolist(), points.tolist()
        # NaN and inf survive a sum of the floats (cheaper than numpy's isfinite or sum).
        if not math.isfinite(sum(map(sum, forces_list)) + sum(map(sum, points_list))):
            raise ParameterError(
                "forces_sensor_n", forces_sensor_n, "need finite (K, 3) forces and points"
            )
        if on not in self._contact:
            raise ParameterError("on", on, "expected 'object' or 'gripper'")
        self._contact[on] = _wrench_about_sensor(forces_list, points_list)
        self._update_external()

    def clear_contact(self) -> None:
        """Remove every external contact force."""
        self._contact = {"object": np.zeros(6), "gripper": np.zeros(6)}
        self._update_external()

    def set_person_holding(self, holding: bool) -> None:
        """Whether a person has hold of the object (decides handed over vs dropped)."""
        self.truth.person_holding = bool(holding)

    def inject_sensor_fault(self, kind: str, duration_s: float, magnitude: float = 0.0) -> None:
        """Make the sensor misbehave from the next sample for ``duration_s`` [s]; ``kind`` is
        one of nan | stale | saturate | spike | bias_jump | dropout (see robot.sim.sensor)."""
        self._sensor.inject(kind, self._t_s + 0.5 * self.period_s, duration_s, magnitude)

    @property
    def steps(self) -> int:
        """Periods simulated so far."""
        return self._steps

    # --- internals --------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise BackendError("the simulated UR5e is closed")

    def _set_attached(self, attached: bool) -> None:
        self.truth.object_attached = attached
        self._settled = None
        self._sensor_now = (
            self._sensor_models[attached],
            self._sensor_data[attached],
            self._sensor_forces[attached],
        )
        self._arm.set_model(self._models[attached])
        self._update_external()

    def _release(self) -> None:
        self.truth.object_between_fingers = False
        if self.truth.person_holding:
            self.truth.object_taken = True
        else:
            self.truth.object_dropped = True
        self._set_attached(False)

    def _update_external(self) -> None:
        gripper = self._contact["gripper"]
        wrench = gripper + self._contact["object"] if self.truth.object_attached else gripper.copy()
        self.truth.contact_wrench_sensor = wrench
        self._settled = None  # the ringing must see the change
        values = wrench.tolist()
        self._contact_force = values[:3]
        if not any(values):  # np.any costs ~5 us for six values
            self._fext_sensor = None
            self._arm.set_external_wrench_joint6(None)
            return
        # Written into a kept Force (building one from an array costs ~2 us); the result is
        # kept in a name: ``.vector`` is a view into the Force, which must outlive its use.
        self._wrench_sensor_force.vector = wrench
        wrench_joint6 = self._flange_in_joint6.act(self._wrench_sensor_force)
        self._arm.set_external_wrench_joint6(wrench_joint6.vector)
        if self._fext_sensor is None:
            self._fext_sensor = pin.StdVec_Force()
            for _ in range(7):
                self._fext_sensor.append(pin.Force.Zero())
            self._fext_sensor_joint6 = self._fext_sensor[6]  # a reference: written in place
        self._fext_sensor_joint6.vector = wrench  # the sensor model's joint 6 frame is the sensor

    def _measure(self) -> np.ndarray:
        """One raw reading at the current true state; updates the truth's noiseless wrench."""
        model, data, force_joint6 = self._sensor_now
        arm = self._arm
        q, dq, ddq = arm.q_rad, arm.dq_rad_s, arm.ddq_rad_s2
        still = False
        if self._fext_sensor is not None:
            pin.rnea(model, data, q, dq, ddq, self._fext_sensor)
            self._rnea_inputs = None
        elif (
            self._rnea_inputs is None
            or data is not self._rnea_inputs[0]
            or q is not self._rnea_inputs[1]
            or dq is not self._rnea_inputs[2]
            or ddq is not self._rnea_inputs[3]
        ):
            pin.rnea(model, data, q, dq, ddq)
            # The arm hands out the same (read-only) arrays while it holds still at a fixed
            # point: then data.f already holds this wrench (speed; data is only ours).
            self._rnea_inputs = (data, q, dq, ddq)
        else:
            still = True
        true_sensor = force_joint6.vector
        self.truth.wrench_true_sensor = true_sensor
        errors = self._errors
        if errors is not None:
            if still and self._settled is not None and self.skip_settled_errors:
                # The same state as last sample, no contact, and the error model settled on
                # a fixed point there: it gives the same output again (speed).
                sensed = self._settled
            else:
                accel, rotation = self._flange_motion(ddq)
                sensed = errors.sense(
                    true_sensor, q, accel, rotation, self._contact_force, self._t_s
                )
                self._settled = sensed if still and errors.settled else None
            reading = self._sensor.sample(sensed, self._t_s)
        else:
            reading = self._sensor.sample(true_sensor, self._t_s)
        self.truth.t_s = self._t_s
        reading.setflags(write=False)
        return reading

    def _flange_motion(self, ddq: np.ndarray) -> tuple[tuple[float, float, float], list]:
        """The flange's linear acceleration [m/s^2] (gravity excluded, base frame) and its
        orientation in the base frame (rows) after this sample's rnea; the last ones again
        while the arm hands out the same ``ddq``."""
        if ddq is self._accel_ddq:
            return self._flange
        key = self._arm.q_rad.tobytes() + ddq.tobytes()
        if key == self._flange_key:  # the same pose and acceleration (a steady push)
            self._accel_ddq = ddq
            return self._flange
        self._flange_key = key
        model, data, _ = self._sensor_now
        attached = self.truth.object_attached
        pin.forwardKinematics(model, data, self._arm.q_rad)  # rnea leaves the poses alone
        rows = self._sensor_poses[attached].rotation.tolist()
        lx, ly, lz = self._sensor_accels[attached].linear.tolist()
        # rnea's acceleration includes "minus gravity": a_gf = R^T (a - g), g = (0, 0, -9.81),
        # so a = R a_gf + g.
        r0, r1, r2 = rows
        accel = (
            r0[0] * lx + r0[1] * ly + r0[2] * lz,
            r1[0] * lx + r1[1] * ly + r1[2] * lz,
            r2[0] * lx + r2[1] * ly + r2[2] * lz - GRAVITY_M_S2,
        )
        self._accel_ddq, self._flange = ddq, (accel, rows)
        return self._flange
