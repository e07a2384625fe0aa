"""Wrist compensation on the simulated UR5e: residual force without contact, drift, cost.

For object masses 0.2, 1.0 and 2.0 kg the payload is first identified (8 poses, as
``handover calibrate``); then, without any contact, the compensated force is recorded

- at rest (2 s in each of three poses),
- along a slow motion (default limits 0.5 rad/s, 1 rad/s^2, 5 rad/s^3),
- along a fast motion (1 rad/s, 2 rad/s^2, 10 rad/s^3: the requirement's envelope),

with the inertial term fed by the commanded trajectory's acceleration, by a backward
difference of the measured joint velocity, by that difference low-passed at 50 Hz (the
default) or 20 Hz, and with the inertial term off. Printed per case: the worst per-axis
|mean| [N] and the worst per-axis std as a multiple of the sensor's white noise
(requirement: |mean| < 0.3 N, std <= 1.2x). Then the bias error after 60 s of drift with
and without the tracker, and the median cost of one update [us]. The last column, the
largest 50 ms average of any force axis, shows the transient error a contact detector sees.

Run: ``.venv/bin/python benchmarks/bench_compensation.py``
"""

from __future__ import annotations

import time

import numpy as np

from robot.backend import GripperState
from robot.compensation import CompensationSettings, JointAccelerationEstimator, WristCompensator
from robot.identification import calibrate_payload, move_to
from robot.model import ROBOTIQ_2F85, InertialParams, UR5eModel
from robot.sim import SensorParams, SimParams, SimUR5e
from robot.trajectory import JointTrajectory, MotionLimits

OBJECT_MASSES_KG = (0.2, 1.0, 2.0)
HOME_RAD = np.array([0.0, -1.9, 1.9, -1.57, -1.57, 0.0])
MOTION_OFFSETS_RAD = (
    np.array([0.9, 0.4, -0.5, 0.8, 0.7, 1.2]),
    np.array([-0.7, -0.3, 0.6, -0.9, -0.6, -1.0]),
)
REST_OFFSETS_RAD = (np.zeros(6), MOTION_OFFSETS_RAD[0], MOTION_OFFSETS_RAD[1])
SLOW = MotionLimits()
FAST = MotionLimits(1.0, 2.0, 10.0)
SOURCES = ("commanded", "difference", "filtered 50 Hz", "filtered 20 Hz", "no inertial term")


def grasping_sim(mass_kg: float, seed: int, params: SimParams | None = None) -> SimUR5e:
    inertia = mass_kg * 0.06**2 / 6.0
    payload = InertialParams(mass_kg, (0.006, -0.004, 0.15), (inertia,) * 3 + (0.0,) * 3)
    sim = SimUR5e(params or SimParams(), payload, np.random.default_rng(seed), HOME_RAD)
    sim.set_gripper(True)
    while sim.read().gripper is not GripperState.CLOSED:
        sim.command_joints(HOME_RAD)
        sim.sync()
    return sim


def record(
    sim: SimUR5e, model: UR5eModel, bias: np.ndarray, load: InertialParams, case: str
) -> dict[str, np.ndarray]:
    """Compensated forces [N] (T, 3) per acceleration source for one case."""
    comps = {
        source: WristCompensator(
            model,
            bias,
            load,
            CompensationSettings(inertial_term=source != "no inertial term"),
        )
        for source in SOURCES
    }
    filtered = JointAccelerationEstimator(cutoff_hz=50.0)
    filtered_20 = JointAccelerationEstimator(cutoff_hz=20.0)
    forces: dict[str, list[np.ndarray]] = {source: [] for source in SOURCES}
    previous_dq = sim.read().dq_rad_s.copy()

    def cycle(q_cmd: np.ndarray, ddq_cmd: np.ndarray) -> None:
        nonlocal previous_dq, filtered, filtered_20
        sim.command_joints(q_cmd)
        sim.sync()
        s = sim.read()
        ddq = {
            "commanded": ddq_cmd,
            "difference": (s.dq_rad_s - previous_dq) / sim.period_s,
            "filtered 50 Hz": filtered.update(s.dq_rad_s),
            "filtered 20 Hz": filtered_20.update(s.dq_rad_s),
            "no inertial term": ddq_cmd,
        }
        previous_dq = s.dq_rad_s.copy()
        for source, comp in comps.items():
            contact = comp.update(s.q_rad, s.dq_rad_s, ddq[source], s.wrench_sensor)
            forces[source].append(contact.wrench_contact_sensor[:3])

    if case == "rest":
        for offset in REST_OFFSETS_RAD:
            goal = HOME_RAD + offset
            move_to(sim, goal, FAST)
            for _ in range(250):  # settle 0.5 s
                sim.command_joints(goal)
                sim.sync()
            filtered = JointAccelerationEstimator(cutoff_hz=50.0)
            filtered_20 = JointAccelerationEstimator(cutoff_hz=20.0)
            previous_dq = sim.read().dq_rad_s.copy()
            for _ in range(1000):
                cycle(goal, np.zeros(6))
    else:
        limits = SLOW if case == "slow motion" else FAST
        move_to(sim, HOME_RAD, FAST)
        previous_dq = sim.read().dq_rad_s.copy()
        trajectory = JointTrajectory(sim.read().q_rad, limits)
        for offset in (*MOTION_OFFSETS_RAD, np.zeros(6)):
            trajectory.set_target(HOME_RAD + offset)
            while not trajectory.done:
                sample = trajectory.step()
                cycle(sample.q_rad, sample.ddq_rad_s2)
    return {source: np.asarray(f) for source, f in forces.items()}


def drift_error(drift_n_per_sqrt_s: float, tracker: bool, seed: int, model: UR5eModel) -> float:
    """Worst force-axis bias error [N] after 60 s at rest, starting from the true bias."""
    params = SimParams(sensor=SensorParams(drift_n_per_sqrt_s=drift_n_per_sqrt_s))
    sim = grasping_sim(1.0, seed, params)
    load = sim.truth.tool.combined(sim.truth.payload)
    settings = CompensationSettings(drift_time_constant_s=5.0 if tracker else 0.0)
    comp = WristCompensator(model, sim.truth.bias_sensor.copy(), load, settings)
    q = sim.read().q_rad.copy()
    for _ in range(30_000):
        sim.command_joints(q)
        sim.sync()
        s = sim.read()
        comp.update(s.q_rad, s.dq_rad_s, np.zeros(6), s.wrench_sensor, contact_free=True)
    return float(np.max(np.abs(comp.bias[:3] - sim.truth.bias_sensor[:3])))


def update_costs_us(model: UR5eModel) -> dict[str, float]:
    """Median cost [us] of one call, interleaved so that machine load affects all alike."""
    calls = {
        "update, inertial term": WristCompensator(model, np.zeros(6), ROBOTIQ_2F85).update,
        "update, no inertial term": WristCompensator(
            model, np.zeros(6), ROBOTIQ_2F85, CompensationSettings(inertial_term=False)
        ).update,
    }
    estimator = JointAccelerationEstimator()
    rng = np.random.default_rng(0)
    q, dq, ddq, w = (rng.standard_normal((5000, 6)) for _ in range(4))
    times: dict[str, list[int]] = {name: [] for name in (*calls, "acceleration estimate")}
    for i in range(5000):
        for name, call in calls.items():
            start = time.perf_counter_ns()
            call(q[i], dq[i], ddq[i], w[i])
            times[name].append(time.perf_counter_ns() - start)
        start = time.perf_counter_ns()
        estimator.update(dq[i])
        times["acceleration estimate"].append(time.perf_counter_ns() - start)
    return {name: float(np.median(t[500:])) / 1000.0 for name, t in times.items()}


def main() -> None:
    model = UR5eModel()
    noise_n = SensorParams().noise_std_n
    print(f"compensated force without contact; sensor white noise {noise_n} N per axis")
    print(
        "object kg | case        | ddq source       | worst |mean| N | worst std / noise "
        "| peak |50 ms mean| N"
    )
    for mass in OBJECT_MASSES_KG:
        sim = grasping_sim(mass, seed=int(mass * 10) + 1)
        estimate = calibrate_payload(sim, model, 8)
        load = estimate.to_inertial_params()
        for case in ("rest", "slow motion", "fast motion"):
            forces = record(sim, model, estimate.bias, load, case)
            for source in SOURCES:
                if case == "rest" and source != "difference" and source != "no inertial term":
                    continue  # at rest every source reads the same as "difference"
                f = forces[source]
                worst_mean = float(np.max(np.abs(f.mean(axis=0))))
                worst_std = float(np.max(f.std(axis=0))) / noise_n
                kernel = np.ones(25) / 25.0
                peak = max(float(np.max(np.abs(np.convolve(a, kernel, "valid")))) for a in f.T)
                ok = worst_mean < 0.3 and worst_std <= 1.2
                print(
                    f"{mass:9.1f} | {case:11s} | {source:16s} | {worst_mean:14.3f} | "
                    f"{worst_std:17.2f} | {peak:8.3f}{'' if ok else '   (outside requirement)'}"
                )
    print("bias error after 60 s at rest, worst force axis [N]:")
    for drift in (0.01, 0.1):
        on = drift_error(drift, True, 31, model)
        off = drift_error(drift, False, 31, model)
        print(f"  drift {drift} N/sqrt(s): tracker (tau 5 s) {on:.3f}, without tracker {off:.3f}")
    costs = update_costs_us(model)
    print("median cost per 500 Hz cycle: " + ", ".join(f"{k} {v:.1f} us" for k, v in costs.items()))


if __name__ == "__main__":
    main()
