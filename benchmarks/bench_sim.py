"""Speed of the simulated UR5e: steps per second and real-time factor (requirement: >= 50x).

Cases, each the median of ``RUNS`` runs of ``STEPS`` 2 ms periods (one ``sync()`` plus one
``read()``, as the control loop calls them):

- rest: holding a 1 kg object at the home pose;
- motion: a Ruckig joint trajectory, ``command_joints()`` every period (Ruckig included);
- replay: the same targets computed beforehand (the sim alone, commanded every period);
- contact: at rest with an external force on the object (``aba`` with ``fext``);
- touched: at rest with a person's three contact points whose forces change every period
  (``apply_contact()`` every period, as the simulated person calls it during a grab).

Printed per case: microseconds per period, real-time factor by wall clock and by this
process's CPU time (the machine is shared: CPU time is what others cannot steal), and
the cost of one 6-element numpy addition and of one ``pin.aba`` call measured alongside
(fixed work: they tell a slow simulator from a busy machine). Then the split of one period
between arm, sensor, read(), command_joints() and apply_contact().

- rest: holding still, the servo sits at an exact fixed point, so the arm's step and the
  sensor's ``rnea`` are skipped (same bits): this case shows that shortcut, replay the
  moving arm.

Every case runs twice in the same sitting: with ``errors = "ideal"`` (the sensor's bias,
drift and noise only: the simulator without its error model) and ``"realistic"`` (the
error model of :mod:`robot.sim.errors` at sensor.toml's default ranges); the ratio column
is realistic / ideal, what the error model costs.

Run: ``.venv/bin/python benchmarks/bench_sim.py``
"""

from __future__ import annotations

import statistics
import time
import timeit
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from robot.model import InertialParams, UR5eModel
from robot.sim import SensorParams, SimParams, SimUR5e
from robot.trajectory import JointTrajectory, MotionLimits

RUNS = 7
STEPS = 2500  # 5 s of simulated time per run
HOME_RAD = np.array([0.0, -1.9, 1.9, -1.57, -1.57, 0.0])
OBJECT = InertialParams(1.0, (0.0, 0.0, 0.05), (6e-4, 6e-4, 6e-4, 0.0, 0.0, 0.0))


def _holding(seed: int, errors: str = "realistic") -> SimUR5e:
    params = SimParams(sensor=SensorParams(errors=errors))  # type: ignore[arg-type]
    sim = SimUR5e(params, OBJECT, np.random.default_rng(seed), HOME_RAD)
    sim.set_gripper(True)
    for _ in range(200):
        sim.sync()
    return sim


def _rest(sim: SimUR5e) -> Callable[[], None]:
    def loop() -> None:
        for _ in range(STEPS):
            sim.sync()
            sim.read()

    return loop


def _motion(sim: SimUR5e) -> Callable[[], None]:
    trajectory = JointTrajectory(sim.read().q_rad, MotionLimits(1.0, 2.0, 10.0))
    goals = [HOME_RAD + np.array([0.8, 0.4, -0.5, 0.7, 0.6, 1.0]), HOME_RAD]

    def loop() -> None:
        for _ in range(STEPS):
            if trajectory.done:
                trajectory.set_target(goals[0])
                goals.reverse()
            sim.command_joints(trajectory.step().q_rad)
            sim.sync()
            sim.read()

    return loop


def _replay(sim: SimUR5e) -> Callable[[], None]:
    """The motion case with the Ruckig targets computed beforehand: the sim's own cost."""
    trajectory = JointTrajectory(sim.read().q_rad, MotionLimits(1.0, 2.0, 10.0))
    goals = [HOME_RAD + np.array([0.8, 0.4, -0.5, 0.7, 0.6, 1.0]), HOME_RAD]
    targets = []
    for _ in range(STEPS):
        if trajectory.done:
            trajectory.set_target(goals[0])
            goals.reverse()
        targets.append(trajectory.step().q_rad)

    def loop() -> None:
        for target in targets:
            sim.command_joints(target)
            sim.sync()
            sim.read()

    return loop


def _contact(sim: SimUR5e) -> Callable[[], None]:
    sim.apply_contact(np.array([[2.0, -1.0, 4.0]]), np.array([[0.0, 0.01, 0.12]]))
    return _rest(sim)


def _touched(sim: SimUR5e) -> Callable[[], None]:
    forces = 2.0 * np.random.default_rng(3).standard_normal((STEPS, 3, 3))
    points = np.array([[0.0, 0.03, 0.16], [0.0, -0.03, 0.16], [0.0, 0.0, 0.16]])

    def loop() -> None:
        for f in forces:
            sim.apply_contact(f, points)
            sim.sync()
            sim.read()

    return loop


def _yardsticks() -> Callable[[], tuple[float, float]]:
    """A probe of the machine's current speed: us of one 6-element numpy addition and of one
    ``pin.aba`` call on the UR5e (both fixed work, so they show how busy the machine is)."""
    model = UR5eModel().model
    data = model.createData()
    q, v = HOME_RAD.copy(), np.ones(6)

    def probe() -> tuple[float, float]:
        add = timeit.timeit(lambda: v + v, number=2000) / 2000 * 1e6
        aba = timeit.timeit(lambda: pin.aba(model, data, q, v, v), number=1000) / 1000 * 1e6
        return add, aba

    return probe


def _measure(loop: Callable[[], None]) -> tuple[float, float, float, float]:
    """Median wall us/step, CPU us/step, us of one numpy add, us of one pin.aba."""
    probe = _yardsticks()
    wall, cpu, add, aba = [], [], [], []
    for _ in range(RUNS):
        a, b = probe()
        add.append(a)
        aba.append(b)
        w0, c0 = time.perf_counter(), time.process_time()
        loop()
        wall.append((time.perf_counter() - w0) / STEPS * 1e6)
        cpu.append((time.process_time() - c0) / STEPS * 1e6)
    med = statistics.median
    return med(wall), med(cpu), med(add), med(aba)


def main() -> None:
    period_us = SimParams().arm.period_s * 1e6
    print(f"simulated UR5e, {RUNS} runs x {STEPS} periods of {period_us:.0f} us (medians)")
    print(
        f"{'case':<10}{'errors':>10}{'us/step':>10}{'RTF wall':>10}{'RTF cpu':>10}"
        f"{'cpu ratio':>10}{'numpy add us':>14}{'pin.aba us':>12}"
    )
    cases = (
        ("rest", _rest),
        ("motion", _motion),
        ("replay", _replay),
        ("contact", _contact),
        ("touched", _touched),
    )
    for name, make in cases:
        ideal_cpu_us = 0.0
        for errors in ("ideal", "realistic"):
            wall_us, cpu_us, add_us, aba_us = _measure(make(_holding(1, errors)))
            ideal_cpu_us = ideal_cpu_us or cpu_us
            print(
                f"{name:<10}{errors:>10}{wall_us:>10.1f}{period_us / wall_us:>9.1f}x"
                f"{period_us / cpu_us:>9.1f}x{cpu_us / ideal_cpu_us:>9.2f}x"
                f"{add_us:>14.2f}{aba_us:>12.2f}"
            )
    sim = _holding(2)
    parts = {
        # Holding still the arm sits at an exact fixed point: its step and the sensor's rnea
        # are skipped (the replay and motion cases show the moving arm's cost).
        "arm step, holding still": sim._arm.step,
        "sensor sample, holding still": sim._measure,
        "read() -> RobotState": lambda: (setattr(sim, "_state", None), sim.read()),
        "command_joints()": lambda: sim.command_joints(HOME_RAD),
        "apply_contact() (3 points)": lambda: sim.apply_contact(forces, points),
    }
    forces = np.array([[1.0, 2.0, 3.0], [0.5, -1.0, 2.0], [0.0, 0.0, 4.0]])
    points = np.array([[0.0, 0.03, 0.16], [0.0, -0.03, 0.16], [0.0, 0.0, 0.16]])
    print("split of one period (median of 5 x 2000 calls):")
    for label, fn in parts.items():
        us = statistics.median(timeit.repeat(fn, number=2000, repeat=5)) / 2000 * 1e6
        print(f"  {label:<32}{us:>8.1f} us")


if __name__ == "__main__":
    main()
