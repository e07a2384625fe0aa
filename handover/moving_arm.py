"""Recordings of the simulated UR5e carrying an object between home and a handover pose, as
the controller's compensation sees them: the detector's training and benchmark data for a
moving arm.

:func:`record_moving_arm` runs the simulated arm (``sim_configs/sensor.toml``'s error model,
drawn from the seed) through one transport (home to a shipped scenario's handover pose) and
one retreat (back home), carrying the object both ways, at the controller's joint speed
limits, with short rests at each end. Each cycle's reading goes through the loop's own
compensation stages: joint accelerations from
:class:`robot.compensation.JointAccelerationEstimator`, the wrist compensation with the
nominal gripper plus the object identified at rest
(:func:`handover.loop.grasped_object_from_residual`), the bias re-zeroed at rest, drift
tracked while nobody touches (from the truth: the detector's view when it is right). The
result holds, per 500 Hz sample, the compensated contact wrench (sensor frame), the motion
state the loop hands the detector (:data:`perception.motion.MOTION_COLUMNS`: the inertial
force the compensation subtracted and the flange's speed) and the truth: which gesture a
person applies (``touches``: gestures from perception's touch generator, or bumps, applied
through the simulator at given times) and the true contact force.

Nothing here is seen by the controller in an episode: it is offline data (``handover train``,
``benchmarks/bench_moving_detector.py``) made with the same code the loop runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from perception.gestures import LABELS
from perception.motion import MOTION_COLUMNS
from perception.recording import Recording
from perception.touch.trace import ContactTrace
from robot.backend import GripperState
from robot.compensation import CompensationSettings, JointAccelerationEstimator, WristCompensator
from robot.ik import solve_ik
from robot.model import ROBOTIQ_2F85, InertialParams, UR5eModel
from robot.sim import SimParams, SimUR5e
from robot.trajectory import JointTrajectory, MotionLimits

#: The loop's assumption for the object's inertia (a solid cube of this side) [m].
OBJECT_CUBE_SIDE_M = 0.08
#: The centre of mass prior along gravity (between the fingertips), flange frame [m].
COM_PRIOR_M = (0.0, 0.0, 0.15)
#: Rest at home before the transport (bias re-zero, identification), at the handover pose,
#: and after the retreat [s].
REST_START_S = 0.6
REST_BETWEEN_S = 0.5
REST_END_S = 1.0


@dataclass(frozen=True)
class AppliedTouch:
    """A contact applied to the held object: ``trace``'s forces from ``start_s`` (recording
    time [s]); ``gesture``: its label (one of :data:`perception.gestures.LABELS`, or
    ``"bump"``, counted as a touch in the labels)."""

    start_s: float
    trace: ContactTrace
    gesture: str


@dataclass
class MovingArmRecording:
    """One recording: per sample ``t_s`` (n,) [s]; ``wrench_contact_sensor`` (n, 6) [N, Nm];
    ``motion`` (n, 4) in :data:`MOTION_COLUMNS` order [N, N, N, m/s]; ``contact_true_sensor_n``
    (n, 3) the true contact force [N] (sensor frame); ``labels`` (n,) the index in
    :data:`LABELS` of the gesture applied; ``moving`` (n,) the arm commanded to move;
    ``touches`` the applied contacts (start and end in recording time)."""

    t_s: np.ndarray
    wrench_contact_sensor: np.ndarray
    motion: np.ndarray
    contact_true_sensor_n: np.ndarray
    labels: np.ndarray
    moving: np.ndarray
    touches: list[tuple[str, float, float]] = field(default_factory=list)

    @property
    def moving_s(self) -> float:
        """Seconds of commanded motion [s]."""
        return float(self.moving.sum()) / 500.0


def handover_joints(model: UR5eModel, position_m: tuple[float, float, float]) -> np.ndarray:
    """The joint angles [rad] putting the flange gripper-down at ``position_m`` (base)."""
    from handover.episode import HOME_SEED_RAD
    from handover.loop import rotation_from_rpy

    rotation = rotation_from_rpy((3.141592653589793, 0.0, 0.0))
    return solve_ik(model, pin.SE3(rotation, np.asarray(position_m, float)), HOME_SEED_RAD)


def record_moving_arm(
    seed: int,
    handover_position_m: tuple[float, float, float],
    params: SimParams | None = None,
    payload: InertialParams | None = None,
    touches: tuple[AppliedTouch, ...] = (),
    limits: MotionLimits | None = None,
) -> MovingArmRecording:
    """One transport and retreat of the simulated arm (seed ``seed``), see the module doc.

    ``params``: the simulator (default: sim_configs/*.toml, realistic errors); ``payload``:
    the object's truth (default 1 kg, 5 cm below the flange); ``touches``: contacts applied
    at their times (none: nobody touching); ``limits``: joint limits (default the
    controller's speeds, sim_configs/controller.toml).
    """
    from handover.episode import HOME_POSITION_M, load_controller_config
    from handover.loop import grasped_object_from_residual
    from handover.world.sim_params import load_sim_params

    params = params or load_sim_params()
    if limits is None:
        speeds = load_controller_config(None).speeds
        limits = MotionLimits(
            speeds.max_velocity_rad_s, speeds.max_acceleration_rad_s2, speeds.max_jerk_rad_s3
        )
    payload = payload or InertialParams(1.0, (0.0, 0.0, 0.05), (6e-4, 6e-4, 6e-4, 0, 0, 0))
    model = UR5eModel(tool=ROBOTIQ_2F85)
    q_home = handover_joints(model, HOME_POSITION_M)
    q_goal = handover_joints(model, handover_position_m)
    sim = SimUR5e(params, payload, np.random.default_rng(seed), q_home)
    period_s = sim.period_s
    settings = CompensationSettings()
    compensator = WristCompensator(model, np.zeros(6), ROBOTIQ_2F85, settings)
    accel = JointAccelerationEstimator(dt_s=period_s)

    def rest(n: int) -> list[np.ndarray]:
        out = []
        for _ in range(n):
            sim.command_joints(q_home)
            sim.sync()
            state = sim.read()
            ddq = accel.update(state.dq_rad_s)
            c = compensator.update(state.q_rad, state.dq_rad_s, ddq, state.wrench_sensor)
            out.append(c.wrench_contact_sensor)
        return out

    # The loop's start-up and acquire: re-zero with the gripper open, close it on the object;
    # at rest under the gripper-only model the object's weight and moment identify it; the
    # nominal gripper stays what the model removes.
    rest(round(0.3 / period_s))
    compensator.rezero()
    sim.set_gripper(True)
    while sim.read().gripper is not GripperState.CLOSED:
        rest(1)
    samples = rest(round(REST_START_S / period_s))[-round(0.2 / period_s) :]
    mean = np.mean(samples, axis=0)
    gravity_sensor = compensator.rotation_base_sensor.T @ np.array([0.0, 0.0, -1.0])
    mass = float(np.linalg.norm(mean[:3])) / 9.81
    grasp = grasped_object_from_residual(mean, gravity_sensor, mass, np.array(COM_PRIOR_M))
    obj = InertialParams.solid_cube(grasp.mass_kg, grasp.com_m, OBJECT_CUBE_SIDE_M)
    compensator.set_load(ROBOTIQ_2F85.combined(obj))
    rest(round(0.25 / period_s))
    compensator.rezero()

    trajectory = JointTrajectory(
        sim.read().q_rad,
        limits,
        dt_s=period_s,
        q_min_rad=model.q_min_rad,
        q_max_rad=model.q_max_rad,
    )
    plan = [
        ("rest", REST_BETWEEN_S, None),
        ("move", 0.0, q_goal),
        ("rest", REST_BETWEEN_S, None),
        ("move", 0.0, q_home),
        ("rest", REST_END_S, None),
    ]
    rows_w: list[np.ndarray] = []
    rows_m: list[list[float]] = []
    rows_true: list[list[float]] = []
    moving: list[bool] = []
    t0 = sim.read().t_s
    pending = sorted(touches, key=lambda a: a.start_s)
    active: list[AppliedTouch] = []
    labels: list[int] = []
    label_of = {name: i for i, name in enumerate(LABELS)}
    free = True
    for kind, rest_s, goal in plan:
        if goal is not None:
            trajectory.set_target(goal)
        steps = round(rest_s / period_s)
        k = 0
        while (kind == "move" and not trajectory.done) or (kind == "rest" and k < steps):
            k += 1
            q_cmd = trajectory.step().q_rad
            t_rec = len(rows_w) * period_s
            while pending and pending[0].start_s <= t_rec:
                active.append(pending.pop(0))
            forces, points, label = [], [], 0
            for a in list(active):
                i = round((t_rec - a.start_s) / period_s)
                if i >= a.trace.t_s.shape[0]:
                    active.remove(a)
                    continue
                forces.extend(a.trace.forces_n[i].tolist())
                points.extend(a.trace.points_m[i].tolist())
                t_in = t_rec - a.start_s
                if a.trace.onset_s <= t_in < a.trace.offset_s:
                    label = label_of.get(a.gesture, label_of["touch"])
            if forces:
                sim.apply_contact(np.array(forces), np.array(points))
            else:
                sim.clear_contact()
            sim.command_joints(q_cmd)
            sim.sync()
            state = sim.read()
            ddq = accel.update(state.dq_rad_s)
            c = compensator.update(
                state.q_rad, state.dq_rad_s, ddq, state.wrench_sensor, contact_free=free
            )
            motion = compensator.motion_state()
            free = label == 0 and not forces  # the detector's view, idealised: the truth
            rows_w.append(c.wrench_contact_sensor.copy())
            rows_m.append(motion)
            truth = sim.truth.contact_wrench_sensor
            rows_true.append(truth[:3].tolist())
            moving.append(kind == "move")
            labels.append(label)
    del t0
    n = len(rows_w)
    applied = [
        (a.gesture, a.start_s + a.trace.onset_s, a.start_s + a.trace.offset_s) for a in touches
    ]
    assert len(MOTION_COLUMNS) == 4
    return MovingArmRecording(
        t_s=np.arange(n) * period_s,
        wrench_contact_sensor=np.asarray(rows_w),
        motion=np.asarray(rows_m),
        contact_true_sensor_n=np.asarray(rows_true),
        labels=np.asarray(labels, dtype=np.int64),
        moving=np.asarray(moving),
        touches=applied,
    )


#: The training gestures of :func:`training_recordings`, in turn (None: nobody touching).
TRAINING_GESTURES = (None, "tap", "touch", "grab", "slip", "bump")


def training_recordings(
    n: int, seed: int, handover_position_m: tuple[float, float, float] = (0.45, -0.35, 0.35)
) -> list[Recording]:
    """``n`` labelled recordings of the moving arm (:func:`record_moving_arm`, seeds
    ``seed * 100_000 + 50_000 + i``, the error model's whole range): every sixth with nobody
    touching, the others with one gesture of a random person during the transport (a bump
    labelled a touch), as perception's :class:`~perception.recording.Recording` (the contact
    wrench and the motion state; each its own subject, ids from 50,000): what
    ``handover train --moving-arm N`` adds to the training split."""
    from perception.gestures import Gesture
    from perception.recording import Recording, events_from_labels
    from perception.touch import END_EFFECTOR, draw_subject, synthesize
    from perception.touch.touch import HoldStyle, TouchParams, touch

    out = []
    for i in range(n):
        rec_seed = seed * 100_000 + 50_000 + i
        rng = np.random.default_rng([rec_seed, 27])
        kind = TRAINING_GESTURES[i % len(TRAINING_GESTURES)]
        touches: tuple[AppliedTouch, ...] = ()
        start_s = float(rng.uniform(0.7, 2.2))
        if kind == "bump":
            d = rng.normal(size=3)
            d /= np.linalg.norm(d)
            params = TouchParams(
                force_n=float(rng.uniform(10.0, 20.0)),
                duration_s=float(rng.uniform(0.1, 0.4)),
                direction=(float(d[0]), float(d[1]), float(d[2])),
                point_m=(0.0, 0.0, 0.16),
                style=HoldStyle(rise_s=0.05, release_s=0.05),
            )
            touches = (AppliedTouch(start_s, touch(params, rng), "bump"),)
        elif kind is not None:
            person = draw_subject(int(rng.integers(10_000)), rng)
            trace = synthesize(person.draw(Gesture(kind), rng, END_EFFECTOR), rng)
            touches = (AppliedTouch(start_s, trace, kind),)
        rec = record_moving_arm(rec_seed, handover_position_m, touches=touches)
        out.append(
            Recording(
                t_s=rec.t_s,
                wrench_sensor=rec.wrench_contact_sensor,
                labels=rec.labels,
                events=events_from_labels(rec.t_s, rec.labels),
                subject_id=50_000 + i,
                source="moving-arm",
                name=f"moving-arm-{rec_seed}",
                motion=rec.motion,
            )
        )
    return out
