"""``handover sim-check``: run the simulated UR5e and check its wrist sensor against the model.

The simulated arm grasps a 1 kg test object, then (1) rests at the home pose for
``--seconds`` and (2) moves along a short jerk-limited Ruckig trajectory and back. At rest
it compares the mean raw reading, with the sim's true bias removed, to the static wrench the
Pinocchio model predicts, and measures the noise; during the motion it compares the reading
to the model's wrench from the measured joint velocities and their backward-difference
acceleration, and from the commanded acceleration (which the servo lag makes wrong).
``rtf`` is simulated seconds per wall second of the sim alone (sync + read, timed over
another ``--seconds`` at rest); ``rtf_cpu`` the same per second of this process's CPU time
(what a busy machine cannot steal).

Then (3) ``residual_bands_n``: what the controller's own compensation leaves of the reading
with nobody touching, as in an episode (the nominal tool, the test object identified at the
grasp, the loop's drift tracking and re-zero): along the shipped transport and for
``--seconds`` still at the handover pose, each as the RMS of the compensated force's norm
below 5 Hz (the mean included), 5-50 Hz, above 50 Hz and in total, on ``--seed`` with the
configuration's error model (:func:`residual_bands`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from perception.gestures import Gesture

if TYPE_CHECKING:
    import numpy as np

    from behaviors.config import ControllerConfig
    from robot.compensation import CompensationSettings
    from robot.model import InertialParams, UR5eModel
    from robot.sim import SimParams, SimUR5e

NAME = "sim-check"
HELP = "run the simulated UR5e at rest and along a Ruckig motion; sensor statistics vs the model"

MAX_SECONDS = 600.0
#: Home pose: tool pointing down in front of the base [rad].
HOME_RAD = (0.0, -1.9, 1.9, -1.57, -1.57, 0.0)
#: Offsets [rad] of the check motion's goal from home (joints 1-6).
MOTION_OFFSET_RAD = (0.8, 0.4, -0.5, 0.7, 0.6, 1.0)
#: The motion's limits: velocity [rad/s], acceleration [rad/s^2], jerk [rad/s^3].
MOTION_LIMITS = (1.0, 2.0, 10.0)
#: The test object: 1 kg, centre of mass 5 cm out along the flange axis, a 6 cm cube.
TEST_PAYLOAD_MASS_KG = 1.0
TEST_PAYLOAD_COM_M = (0.0, 0.0, 0.05)
TEST_PAYLOAD_INERTIA_KGM2 = (6e-4, 6e-4, 6e-4, 0.0, 0.0, 0.0)
#: The shipped scenario whose handover pose ends the residual bands' transport (all shipped
#: scenarios share it).
BAND_SCENARIO = "cooperative"


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and 0.1 <= value <= MAX_SECONDS):
        raise argparse.ArgumentTypeError(f"expected 0.1..{MAX_SECONDS:g} s, got {value:g}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--seconds", type=_seconds, default=2.0, metavar="S", help="time at rest [s] (default 2)"
    )
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="random seed")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument(
        "--robot-config", type=Path, default=None, metavar="FILE", help="robot.toml to use"
    )
    parser.add_argument(
        "--sensor-config", type=Path, default=None, metavar="FILE", help="sensor.toml to use"
    )


def model_wrench_sensor(
    model: UR5eModel,
    load: InertialParams,
    q_rad: np.ndarray,
    dq_rad_s: np.ndarray,
    ddq_rad_s2: np.ndarray,
) -> np.ndarray:
    """Wrench [N, Nm] (6,) the flange needs to move ``load`` along (q, dq, ddq) against
    gravity, in the sensor frame (what a bias-free, noise-free sensor reads)."""
    import numpy as np
    import pinocchio as pin

    frame = model.sensor_frame_id
    pin.forwardKinematics(model.model, model.data, q_rad, dq_rad_s, ddq_rad_s2)
    rotation = pin.updateFramePlacement(model.model, model.data, frame).rotation
    local = pin.ReferenceFrame.LOCAL
    velocity = pin.getFrameVelocity(model.model, model.data, frame, local)
    accel = pin.getFrameAcceleration(model.model, model.data, frame, local).vector.copy()
    accel[:3] -= rotation.T @ model.model.gravity.linear
    regressor = pin.bodyRegressor(velocity, pin.Motion(accel))
    return np.asarray(regressor @ load.to_vector(), dtype=float)


def _grasp(sim: SimUR5e) -> None:
    sim.set_gripper(True)
    for _ in range(int(round(0.5 / sim.period_s))):  # > the longest gripper delay
        sim.sync()


def _rest_phase(sim: SimUR5e, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Readings at rest and the sim's true bias at each of them [N, Nm] (n, 6)."""
    import numpy as np

    n = int(round(seconds / sim.period_s))
    readings, biases = np.empty((n, 6)), np.empty((n, 6))
    for i in range(n):
        sim.sync()
        readings[i] = sim.read().wrench_sensor
        biases[i] = sim.truth.bias_sensor
    return readings, biases


def _time_sim(sim: SimUR5e, seconds: float) -> tuple[float, float]:
    """Real-time factors of ``seconds`` of bare sync() + read(), by wall and by CPU time."""
    n = int(round(seconds / sim.period_s))
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        sim.sync()
        sim.read()
    wall_s, cpu_s = time.perf_counter() - wall0, time.process_time() - cpu0
    sim_s = n * sim.period_s
    return sim_s / max(wall_s, 1e-9), sim_s / max(cpu_s, 1e-9)


def _motion_phase(
    sim: SimUR5e, model: UR5eModel, load: InertialParams, bias: np.ndarray
) -> dict[str, Any]:
    import numpy as np

    from robot.trajectory import JointTrajectory, MotionLimits

    home = np.array(HOME_RAD)
    trajectory = JointTrajectory(sim.read().q_rad, MotionLimits(*MOTION_LIMITS), sim.period_s)
    measured_err, commanded_err, inertial = [], [], []
    prev_dq = sim.read().dq_rad_s
    for goal in (home + np.array(MOTION_OFFSET_RAD), home):
        trajectory.set_target(goal)
        while not trajectory.done:
            sample = trajectory.step()
            sim.command_joints(sample.q_rad)
            sim.sync()
            state = sim.read()
            ddq = (state.dq_rad_s - prev_dq) / sim.period_s
            prev_dq = state.dq_rad_s
            force = state.wrench_sensor[:3] - bias[:3]
            static = model_wrench_sensor(model, load, state.q_rad, np.zeros(6), np.zeros(6))
            with_measured = model_wrench_sensor(model, load, state.q_rad, state.dq_rad_s, ddq)
            with_commanded = model_wrench_sensor(
                model, load, state.q_rad, state.dq_rad_s, sample.ddq_rad_s2
            )
            measured_err.append(force - with_measured[:3])
            commanded_err.append(force - with_commanded[:3])
            inertial.append(np.linalg.norm(with_measured[:3] - static[:3]))
    m_err, c_err = np.array(measured_err), np.array(commanded_err)
    return {
        "samples": len(m_err),
        "duration_s": len(m_err) * sim.period_s,
        "peak_inertial_force_n": float(np.max(inertial)),
        "residual_rms_n": [float(v) for v in np.sqrt(np.mean(m_err**2, axis=0))],
        "residual_max_n": [float(v) for v in np.max(np.abs(m_err), axis=0)],
        "commanded_accel_residual_rms_n": [float(v) for v in np.sqrt(np.mean(c_err**2, axis=0))],
        "commanded_accel_residual_max_n": [float(v) for v in np.max(np.abs(c_err), axis=0)],
    }


#: The residual bands' edges [Hz]: below the first, between, above the second.
BAND_EDGES_HZ = (5.0, 50.0)
#: Cycles of transport left out at its start: the cycle the load model switches to the
#: identified object still carries the object's weight as "contact" (the detector restarts).
TRANSPORT_SKIP_CYCLES = 10
#: After the handover pose is reached, the still period starts this late (the servo settles
#: and the controller re-zeroes the bias after 0.3 s still) [s].
REST_DELAY_S = 0.5


def force_bands_n(force_n: np.ndarray, period_s: float) -> dict[str, float]:
    """RMS [N] of the norm of the force (n, 3) in each band: ``below_5hz`` (the mean
    included), ``5_to_50hz``, ``above_50hz`` and ``total``; each band is the force's
    Fourier components in it (zero-phase, the whole record at once)."""
    import numpy as np

    f = np.asarray(force_n, dtype=float)
    spectrum = np.fft.rfft(f, axis=0)
    freqs = np.fft.rfftfreq(len(f), period_s)
    low, high = BAND_EDGES_HZ
    bands = {
        "below_5hz": freqs < low,
        "5_to_50hz": (freqs >= low) & (freqs < high),
        "above_50hz": freqs >= high,
    }
    out = {}
    for name, mask in bands.items():
        part = np.fft.irfft(np.where(mask[:, None], spectrum, 0.0), n=len(f), axis=0)
        out[name] = float(np.sqrt(np.mean(np.sum(part**2, axis=1))))
    out["total"] = float(np.sqrt(np.mean(np.sum(f**2, axis=1))))
    return out


class ResidualRunError(RuntimeError):
    """The residual run did not reach the still period (the controller faulted: a noise-free
    sensor, for one, trips the frozen-reading rule)."""


class NobodyTouching:
    """A gesture detector for runs in which nobody touches the arm: it never reports a contact.

    The residual figures measure the compensation, not perception: with the shipped
    detector a false onset on a moving arm would pause the transport (the chart's bump rule)
    and the motion would no longer be the shipped one. With no contact reported, the loop's
    compensation runs as in an episode in which the detector is right."""

    in_contact = False
    current = Gesture.NO_CONTACT
    last_window_t_s = 0.0
    last_probabilities = None

    def push(self, t_s: float, force_sensor_n: np.ndarray) -> tuple[()]:
        del t_s, force_sensor_n
        return ()

    def reset(self, baseline_n: tuple[float, float, float] | None = None) -> None:
        del baseline_n


def episode_residuals(
    params: SimParams,
    seed: int,
    rest_s: float,
    config: ControllerConfig | None = None,
    compensation: CompensationSettings | None = None,
) -> dict[str, np.ndarray]:
    """The compensated contact force [N] (n, 3, base frame) of the controller's own loop on
    the simulated arm, nobody touching: the shipped transport (home to the shipped scenarios'
    handover pose, gripper down, with the 1 kg test object identified at the grasp and the
    nominal tool; from :data:`TRANSPORT_SKIP_CYCLES` after the load model switches) and then
    ``rest_s`` still at the handover pose (from :data:`REST_DELAY_S` after arriving, the bias
    re-zeroed there as in an episode). Keys ``transport`` and ``rest``. The controller is
    ``config`` (default: sim_configs/controller.toml) with :class:`NobodyTouching` for its
    detector, and ``compensation`` its wrist compensation's settings (default: the
    defaults, what an episode uses)."""
    import numpy as np
    import pinocchio as pin

    from behaviors.controller import HandoverController
    from behaviors.states import ChartState
    from handover.clock import SimClock
    from handover.episode import (
        HOME_POSITION_M,
        HOME_SEED_RAD,
        EpisodeTracker,
        drive,
        load_controller_config,
    )
    from handover.loop import HandoverLoop, rotation_from_rpy
    from handover.world.scenario import load_scenario
    from robot.ik import solve_ik
    from robot.model import ROBOTIQ_2F85, InertialParams, UR5eModel
    from robot.sim import SimUR5e
    from robot.trajectory import MotionLimits

    config = config or load_controller_config(None)
    handover = load_scenario(BAND_SCENARIO).handover
    model = UR5eModel(tool=ROBOTIQ_2F85)
    rotation = rotation_from_rpy(handover.orientation_rpy)
    q_home = solve_ik(model, pin.SE3(rotation, np.array(HOME_POSITION_M)), HOME_SEED_RAD)
    payload = InertialParams(TEST_PAYLOAD_MASS_KG, TEST_PAYLOAD_COM_M, TEST_PAYLOAD_INERTIA_KGM2)
    sim = SimUR5e(params, payload, np.random.default_rng(seed), q_home)
    speeds = config.speeds
    limits = MotionLimits(
        speeds.max_velocity_rad_s, speeds.max_acceleration_rad_s2, speeds.max_jerk_rad_s3
    )
    controller = HandoverController(config, HOME_POSITION_M, handover.position_m)
    detector: Any = NobodyTouching()
    route = (HOME_POSITION_M, handover.position_m)
    loop = HandoverLoop(
        sim,
        model,
        controller,
        detector,
        ROBOTIQ_2F85,
        rotation,
        limits,
        compensation=compensation,
        route_m=route,
    )
    # The states before the handover pose is reached (the motion measured runs in them).
    carrying = frozenset({ChartState.IDLE, ChartState.ACQUIRE, ChartState.TRANSPORT})
    transport: list[np.ndarray] = []
    rest: list[np.ndarray] = []
    present_at: list[float] = []

    def observe(record: Any, outputs: Any) -> bool:
        if outputs.state is ChartState.TRANSPORT:
            transport.append(record.force_contact_base_n)
        elif outputs.state is ChartState.PRESENT:
            if not present_at:
                present_at.append(record.t_s)
            since = record.t_s - present_at[0]
            if since >= REST_DELAY_S:
                rest.append(record.force_contact_base_n)
            return since >= REST_DELAY_S + rest_s
        return outputs.state not in carrying  # anything else: stop

    with sim:
        drive(loop, SimClock(sim.period_s), 30.0 + rest_s, EpisodeTracker(), observer=observe)
    if not transport or not rest:
        outputs = loop.last_outputs
        reason = outputs.fault_reason if outputs is not None else None
        state = outputs.state if outputs is not None else "start-up"
        raise ResidualRunError(f"the controller stopped in {state!r}: {reason}")
    return {
        "transport": np.array(transport[TRANSPORT_SKIP_CYCLES:]).reshape(-1, 3),
        "rest": np.array(rest).reshape(-1, 3),
    }


def residual_bands(
    params: SimParams,
    seed: int,
    rest_s: float,
    config: ControllerConfig | None = None,
    compensation: CompensationSettings | None = None,
) -> dict[str, dict[str, float]]:
    """:func:`force_bands_n` of :func:`episode_residuals`' rest and transport [N]."""
    forces = episode_residuals(params, seed, rest_s, config, compensation)
    period = params.arm.period_s
    return {name: force_bands_n(forces[name], period) for name in ("rest", "transport")}


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from handover.world.sim_params import load_sim_params
    from robot.model import InertialParams
    from robot.sim import SimUR5e

    params = load_sim_params(args.robot_config, args.sensor_config)
    payload = InertialParams(TEST_PAYLOAD_MASS_KG, TEST_PAYLOAD_COM_M, TEST_PAYLOAD_INERTIA_KGM2)
    home = np.array(HOME_RAD)
    sim = SimUR5e(params, payload, np.random.default_rng(args.seed), home)
    with sim:
        sys.stderr.write("sim-check: grasping the 1 kg test object\n")
        _grasp(sim)
        load = sim.truth.tool.combined(sim.truth.payload)
        model = sim.model  # same kinematics; the load is passed explicitly
        sys.stderr.write(f"sim-check: {args.seconds:g} s at rest\n")
        readings, biases = _rest_phase(sim, args.seconds)
        bias = biases.mean(axis=0)
        expected = model_wrench_sensor(model, load, home, np.zeros(6), np.zeros(6))
        mean = readings.mean(axis=0)
        std = readings.std(axis=0, ddof=1)
        error = np.abs(mean - bias - expected)
        rtf, rtf_cpu = _time_sim(sim, args.seconds)
        sys.stderr.write("sim-check: Ruckig motion out and back\n")
        motion = _motion_phase(sim, model, load, sim.truth.bias_sensor.copy())
    sys.stderr.write("sim-check: the controller's compensation in transport and at rest\n")
    bands: dict[str, dict[str, float]] | None = None
    bands_error = None
    try:
        bands = residual_bands(params, args.seed, args.seconds)
    except ResidualRunError as exc:
        bands_error = str(exc)
    result: dict[str, Any] = {
        "seed": args.seed,
        "seconds": args.seconds,
        "rtf": float(rtf),
        "rtf_cpu": float(rtf_cpu),
        "step_us": float(1e6 * sim.period_s / rtf),
        "payload_kg": TEST_PAYLOAD_MASS_KG,
        "load_kg": load.mass_kg,
        "noise_std_n": [float(v) for v in std[:3]],
        "noise_std_nm": [float(v) for v in std[3:]],
        "configured_noise_std_n": params.sensor.noise_std_n,
        "configured_noise_std_nm": params.sensor.noise_std_nm,
        "expected_wrench_sensor": [float(v) for v in expected],
        "true_bias_sensor": [float(v) for v in bias],
        "static_force_error_n": [float(v) for v in error[:3]],
        "static_torque_error_nm": [float(v) for v in error[3:]],
        "motion": motion,
        "residual_bands_n": bands,
        "residual_bands_setup": {
            "seed": args.seed,
            "errors": params.sensor.errors,
            "rest_s": args.seconds,
            "object_kg": TEST_PAYLOAD_MASS_KG,
            "transport": f"home to the {BAND_SCENARIO} scenario's handover pose",
            "bands_hz": list(BAND_EDGES_HZ),
            "error": bands_error,
        },
    }
    if args.json:
        sys.stdout.write(json.dumps(result) + "\n")
    else:
        sys.stdout.write(_report(result, mean, len(readings)))
    return 0


def _row(label: str, values: Any, fmt: str = "{:9.3f}") -> str:
    return f"  {label:<26}" + "".join(fmt.format(v) for v in values) + "\n"


def _report(r: dict[str, Any], mean: np.ndarray, n: int) -> str:
    m = r["motion"]
    head = "".join(f"{h:>9}" for h in ("fx [N]", "fy [N]", "fz [N]", "tx [Nm]", "ty [Nm]", "tz"))
    lines = [
        f"sim-check (seed {r['seed']}): {r['load_kg']:.2f} kg on the sensor "
        f"(gripper + {r['payload_kg']:g} kg test object)\n",
        f"real-time factor {r['rtf']:.1f}x ({r['step_us']:.1f} us per 2 ms step; "
        f"{r['rtf_cpu']:.1f}x by process CPU time)\n",
        f"at rest, {n} samples over {r['seconds']:g} s{'':4}{head}\n",
        _row("model (static wrench)", r["expected_wrench_sensor"]),
        _row("true bias", r["true_bias_sensor"]),
        _row("mean reading", mean),
        _row("|mean - bias - model|", r["static_force_error_n"] + r["static_torque_error_nm"]),
        _row("noise std", r["noise_std_n"] + r["noise_std_nm"]),
        f"  (configured noise {r['configured_noise_std_n']:g} N, "
        f"{r['configured_noise_std_nm']:g} Nm per axis)\n",
        f"Ruckig motion, {m['samples']} samples over {m['duration_s']:.2f} s: peak inertial force "
        f"{m['peak_inertial_force_n']:.2f} N\n",
        _row("residual rms, measured acc", m["residual_rms_n"]),
        _row("residual max, measured acc", m["residual_max_n"]),
        _row("residual rms, commanded acc", m["commanded_accel_residual_rms_n"]),
        _row("residual max, commanded acc", m["commanded_accel_residual_max_n"]),
        f"the controller's compensation, nobody touching (errors "
        f"{r['residual_bands_setup']['errors']!r}): RMS of the force's norm [N]\n",
        f"  {'':<26}"
        + "".join(f"{h:>9}" for h in ("< 5 Hz", "5-50 Hz", "> 50 Hz", "total"))
        + "\n",
    ]
    if r["residual_bands_n"] is None:
        lines.append(f"  not measured: {r['residual_bands_setup']['error']}\n")
        return "".join(lines)
    for phase, label in (
        ("rest", "still at the handover pose"),
        ("transport", "shipped transport"),
    ):
        b = r["residual_bands_n"][phase]
        lines.append(_row(label, (b["below_5hz"], b["5_to_50hz"], b["above_50hz"], b["total"])))
    return "".join(lines)
