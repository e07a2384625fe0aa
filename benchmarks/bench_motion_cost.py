"""What the motion state costs the 500 Hz path: the detector's ``push`` with and without it,
and the compensation's :meth:`~robot.compensation.WristCompensator.motion_state`.

One recording of the simulated arm's transport and retreat
(:func:`handover.moving_arm.record_moving_arm`) is pushed through the shipped detector
``--repeat`` times each way, interleaved, one thread; printed: the mean per ``push`` (median
over the repeats) each way and their difference, and the median of ``motion_state`` after
an ``update`` of the compensation on the same arm.

Run: ``.venv/bin/python benchmarks/bench_motion_cost.py [--repeat 7]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from threadpoolctl import threadpool_limits

from handover.moving_arm import record_moving_arm
from perception.detector import GestureDetector
from robot.compensation import WristCompensator
from robot.model import ROBOTIQ_2F85, UR5eModel


def push_us(detector: GestureDetector, rec: object, with_motion: bool) -> float:
    t_list = rec.t_s.tolist()  # type: ignore[attr-defined]
    forces = rec.wrench_contact_sensor[:, :3].copy()  # type: ignore[attr-defined]
    motion = rec.motion.tolist() if with_motion else [None] * len(t_list)  # type: ignore[attr-defined]
    detector.reset(baseline_n=(0.0, 0.0, 0.0))
    start = time.perf_counter_ns()
    for t, f, m in zip(t_list, forces, motion, strict=True):
        detector.push(t, f, m)
    return (time.perf_counter_ns() - start) / 1000.0 / len(t_list)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    threadpool_limits(limits=1)
    rec = record_moving_arm(0, (0.45, -0.35, 0.35))
    detector = GestureDetector.default()
    without, with_ = [], []
    for _ in range(args.repeat):
        without.append(push_us(detector, rec, False))
        with_.append(push_us(detector, rec, True))
    a, b = statistics.median(without), statistics.median(with_)
    model = UR5eModel(tool=ROBOTIQ_2F85)
    comp = WristCompensator(model, np.zeros(6), ROBOTIQ_2F85)
    q = np.array([3.324, -1.646, 2.294, -2.219, -1.571, -1.389])
    dq, ddq = np.full(6, 0.2), np.full(6, 0.5)
    comp.update(q, dq, ddq, np.zeros(6))
    samples = []
    for _ in range(args.repeat):
        start = time.perf_counter_ns()
        for _ in range(2000):
            comp.motion_state()
        samples.append((time.perf_counter_ns() - start) / 1000.0 / 2000)
    m = statistics.median(samples)
    print(f"motion state cost, {time.strftime('%Y-%m-%d')}, {args.repeat} repeats")
    print(
        f"detector push, mean per sample: forces only {a:.2f} us, with motion {b:.2f} us "
        f"(+{b - a:.2f} us, x{b / a:.3f})"
    )
    print(f"compensation motion_state(): {m:.2f} us")
    print(f"added per 2 ms cycle: {b - a + m:.2f} us ({100 * (b - a + m) / 2000:.2f} % of it)")


if __name__ == "__main__":
    main()
