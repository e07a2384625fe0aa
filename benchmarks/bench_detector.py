"""Benchmark of the streaming gesture detector with the shipped model.

Prints, measured in one run on this machine (one torch thread):

- the cost of classifying one window (median; the detector's ``predict_window`` and a batch of
  one through ``predict_proba``) and of ``push`` per 500 Hz sample (median of the samples
  without a classification, of those with one, and the mean);
- on recordings of the model's held-out test subjects (new recordings, never trained on):
  contact onset latency, correct-gesture onset latency per gesture (median, 95th percentile,
  share never found), tap recall overall and for taps below 3 N at the sensor, the onset
  confusion (how many true gestures of each kind ever got an onset naming another, above all
  a grab: the chart releases on a grab), and onsets outside any gesture;
- false onsets per 10 minutes of no-contact signal: the dataset's no-contact background of
  each test subject (sensor noise, offset, drift, arm vibration) and, when the robot simulation
  is importable, the compensated wrench of the simulated UR5e moving through Ruckig
  trajectories (see bench_detector_arm in this file).

Usage: ``python benchmarks/bench_detector.py [--minutes M] [--quiet-minutes Q] [--arm-minutes A]
[--model PATH] [--subjects 1,2,...] [--set FIELD=VALUE ...]``.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from perception.dataset import subject_recordings
from perception.detector import GestureDetector
from perception.gestures import Gesture, GestureEvent
from perception.models.detector_model import DetectorModel, load_default_detector_model
from perception.recording import Recording
from perception.touch import draw_background, no_contact

LOW_TAP_N = 3.0


def run_detector(detector: GestureDetector, rec: Recording) -> list[GestureEvent]:
    detector.reset()
    events: list[GestureEvent] = []
    for t, w in zip(rec.t_s.tolist(), wrench_rows(rec, detector._c), strict=True):
        events.extend(detector.push(t, w))
    return events


def wrench_rows(rec: Recording, channels: int) -> np.ndarray:
    return rec.wrench_sensor[:, :channels]


@dataclass
class Scores:
    contact_latency_s: list[float] = field(default_factory=list)
    gesture_latency_s: dict[str, list[float]] = field(default_factory=dict)
    taps: int = 0
    taps_found: int = 0
    low_taps: int = 0
    low_taps_found: int = 0
    stray_onsets: int = 0
    revisions: int = 0
    gestures: int = 0
    seconds: float = 0.0
    # true gesture -> how many of them ever got an onset (first guess or revision) naming each
    named: dict[str, dict[str, int]] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)


def score(rec: Recording, events: list[GestureEvent], scores: Scores) -> None:
    """Match detector events to the recording's true gestures and add to ``scores``."""
    onsets = [e for e in events if e.kind == "onset"]
    force = rec.wrench_sensor[:, :3]
    fs = rec.fs_hz
    matched: set[int] = set()
    for a_s, b_s, g in rec.events:
        lo, hi = a_s - 0.1, b_s + 0.25
        mine = [(i, e) for i, e in enumerate(onsets) if lo <= e.t_s <= hi]
        matched.update(i for i, _ in mine)
        if mine:
            scores.contact_latency_s.append(mine[0][1].t_s - a_s)
        right = [e.t_s - a_s for _, e in mine if e.gesture is g]
        scores.counts[g.value] = scores.counts.get(g.value, 0) + 1
        row = scores.named.setdefault(g.value, {})
        for name in {e.gesture.value for _, e in mine}:
            row[name] = row.get(name, 0) + 1
        scores.gesture_latency_s.setdefault(g.value, []).append(right[0] if right else np.inf)
        if g is Gesture.TAP:
            a, b = int(a_s * fs), int(b_s * fs) + 1
            before = force[max(a - int(0.2 * fs), 0) : a]
            peak_n = float(np.linalg.norm(force[a:b] - np.median(before, axis=0), axis=1).max())
            revised = any(e.revision and e.gesture is not Gesture.TAP for _, e in mine)
            found = bool(right) and not revised
            scores.taps += 1
            scores.taps_found += found
            if peak_n < LOW_TAP_N:
                scores.low_taps += 1
                scores.low_taps_found += found
    scores.revisions += sum(1 for e in onsets if e.revision)
    scores.gestures += len(rec.events)
    scores.stray_onsets += sum(
        1 for i, e in enumerate(onsets) if i not in matched and not e.revision
    )
    scores.seconds += rec.duration_s


def timing(model: DetectorModel, rec: Recording) -> dict[str, float]:
    x = rec.wrench_sensor[:300, : model.input_channels][None].astype(np.float32)
    for _ in range(100):
        model.predict_proba(x)
    per_window, per_batch = [], []
    for _ in range(2000):
        t0 = time.perf_counter()
        model.predict_window(x[0])
        t1 = time.perf_counter()
        model.predict_proba(x)
        per_window.append(t1 - t0)
        per_batch.append(time.perf_counter() - t1)
    detector = GestureDetector(model)
    plain, hop = [], []
    n_hop = detector._hop_samples
    rows = wrench_rows(rec, model.input_channels)
    for k, (t, w) in enumerate(zip(rec.t_s.tolist(), rows, strict=True)):
        t0 = time.perf_counter()
        detector.push(t, w)
        (hop if (k + 1) % n_hop == 0 else plain).append(time.perf_counter() - t0)
    return {
        "window_ms": float(np.median(per_window)) * 1e3,
        "batch_of_one_ms": float(np.median(per_batch)) * 1e3,
        "push_plain_us": float(np.median(plain)) * 1e6,
        "push_hop_us": float(np.median(hop)) * 1e6,
        "push_mean_us": float(np.mean(plain + hop)) * 1e6,
        "push_p99_us": float(np.percentile(plain + hop, 99)) * 1e6,
    }


def quiet_false_onsets(
    detector: GestureDetector, seed: int, ids: list[int], minutes: float
) -> tuple[int, float]:
    """False onsets over ``minutes`` of no-contact background per subject id."""
    onsets, seconds = 0, 0.0
    for i in ids:
        rng = np.random.default_rng([seed, i, 77])
        n = int(minutes * 60 * 500)
        wrench = no_contact(n, draw_background(rng), rng)
        t_s = np.arange(n) / 500.0
        detector.reset()
        for t, w in zip(t_s.tolist(), wrench[:, : detector._c], strict=True):
            onsets += sum(1 for e in detector.push(t, w) if e.kind == "onset" and not e.revision)
        seconds += n / 500.0
    return onsets, seconds


def arm_false_onsets(detector: GestureDetector, seed: int, minutes: float) -> tuple[int, float]:
    """False onsets on the compensated wrench of the simulated UR5e holding an object and
    moving through random Ruckig trajectories (no one touching), as the demo loop computes
    it: payload calibrated, inertial term from estimated joint accelerations, drift tracking
    while the detector sees no contact."""
    from robot.backend import GripperState
    from robot.compensation import JointAccelerationEstimator, WristCompensator
    from robot.identification import calibrate_payload
    from robot.model import InertialParams, UR5eModel
    from robot.sim import SimParams, SimUR5e
    from robot.trajectory import JointTrajectory, MotionLimits

    rng = np.random.default_rng([seed, 99])
    home = np.array([0.0, -1.9, 1.9, -1.57, -1.57, 0.0])
    obj = InertialParams(0.8, (0.0, 0.01, 0.14), (8e-4, 8e-4, 4e-4, 0.0, 0.0, 0.0))
    sim = SimUR5e(SimParams(), obj, rng, home)
    sim.set_gripper(True)
    while sim.read().gripper is not GripperState.CLOSED:
        sim.command_joints(home)
        sim.sync()
    model = UR5eModel()
    limits = MotionLimits(0.6, 1.2, 6.0)  # rad/s, rad/s^2, rad/s^3: slow, near a person
    estimate = calibrate_payload(sim, model, 8, limits, settle_s=0.3, average_s=0.5)
    compensator = WristCompensator(model, estimate.bias, estimate.to_inertial_params())
    estimator = JointAccelerationEstimator(cutoff_hz=100.0)
    trajectory = JointTrajectory(sim.read().q_rad, limits)
    detector.reset()
    onsets, n = 0, int(minutes * 60 * 500)
    for _ in range(n):
        if trajectory.done:
            trajectory.set_target(home + rng.uniform(-1, 1, 6) * [0.8, 0.35, 0.35, 0.6, 0.6, 1.0])
        sim.command_joints(trajectory.step().q_rad)
        sim.sync()
        state = sim.read()
        ddq = estimator.update(state.dq_rad_s)
        free = not detector.in_contact
        c = compensator.update(state.q_rad, state.dq_rad_s, ddq, state.wrench_sensor, free)
        wrench = c.wrench_contact_sensor[: detector._c]
        onsets += sum(1 for e in detector.push(state.t_s, wrench) if e.kind == "onset")
    return onsets, n / 500.0


def pct(values: list[float], q: float) -> float:
    """The q-th percentile; never-found gestures count as infinitely late ("inf", not the
    NaN that interpolating between two infinities gives)."""
    if not values:
        return float("nan")
    with np.errstate(invalid="ignore"):  # inf - inf between two never-found gestures
        result = float(np.percentile(np.asarray(values), q))
    return float("inf") if math.isnan(result) else result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=2.0, help="per test subject")
    parser.add_argument("--quiet-minutes", type=float, default=5.0, help="per test subject")
    parser.add_argument("--arm-minutes", type=float, default=10.0, help="moving arm, 0: skip")
    parser.add_argument("--model", help="model file (default: the shipped model)")
    parser.add_argument(
        "--subjects",
        help="comma-separated subject ids to record (default: the model's test subjects); "
        "to compare two models, give subjects neither trained on",
    )
    parser.add_argument(
        "--set", nargs="*", default=[], metavar="FIELD=VALUE", help="DetectorConfig overrides"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    model = load_default_detector_model() if args.model is None else DetectorModel.load(args.model)
    training = model.header.training
    seed = int(training.get("seed", 0))
    test_ids = [int(i) for i in training.get("subjects", {}).get("test", [])]
    if args.subjects:
        test_ids = [int(i) for i in args.subjects.split(",")]
    recs = [r for i in test_ids for r in subject_recordings(seed, i, args.minutes, round_index=5)]

    t = timing(model, recs[0])
    print(
        f"classify one window: median {t['window_ms']:.3f} ms (predict_window, the detector's "
        f"path; predict_proba of a batch of one {t['batch_of_one_ms']:.3f} ms; one thread)"
    )
    print(
        f"push one sample: median {t['push_plain_us']:.1f} us without classification, "
        f"{t['push_hop_us']:.1f} us with one; mean {t['push_mean_us']:.1f} us "
        f"({t['push_mean_us'] / 2000 * 100:.1f} % of a 2 ms cycle), p99 {t['push_p99_us']:.0f} us"
    )

    overrides = {k: float(v) for k, v in (item.split("=") for item in args.set)}
    overrides = {
        k: int(v) if k.endswith(("_hops", "_samples")) else v for k, v in overrides.items()
    }
    detector = GestureDetector(model, **overrides)
    scores = Scores()
    for rec in recs:
        score(rec, run_detector(detector, rec), scores)
    print(f"held-out subjects {test_ids}: {scores.seconds / 60:.1f} min of gestures")
    c = scores.contact_latency_s
    print(f"contact onset latency: median {pct(c, 50) * 1e3:.0f} ms, p95 {pct(c, 95) * 1e3:.0f} ms")
    for g in ("tap", "touch", "grab", "slip"):
        lat = scores.gesture_latency_s.get(g, [])
        found = [v for v in lat if np.isfinite(v)]
        print(
            f"correct-gesture onset latency {g:5s}: median {pct(lat, 50) * 1e3:.0f} ms, "
            f"p95 {pct(lat, 95) * 1e3:.0f} ms, never found {1 - len(found) / max(len(lat), 1):.1%}"
            f" (n = {len(lat)})"
        )
    print(
        f"tap recall: {scores.taps_found / max(scores.taps, 1):.1%} of {scores.taps}; "
        f"below {LOW_TAP_N:.0f} N: {scores.low_taps_found / max(scores.low_taps, 1):.1%} "
        f"of {scores.low_taps}"
    )
    print("onset confusion (share of each true gesture ever given an onset naming ...):")
    for g in ("tap", "touch", "grab", "slip"):
        n_g = scores.counts.get(g, 0)
        row = scores.named.get(g, {})
        cells = ", ".join(
            f"{h} {row.get(h, 0)}/{n_g}" for h in ("tap", "touch", "grab", "slip") if h != g
        )
        print(f"  {g:5s} (n = {n_g}): {cells}")
    false_grab = sum(scores.named.get(g, {}).get("grab", 0) for g in ("tap", "touch", "slip"))
    others = sum(scores.counts.get(g, 0) for g in ("tap", "touch", "slip"))
    print(f"  taps, touches and slips ever named a grab: {false_grab} of {others}")
    print(
        f"onsets outside any gesture: {scores.stray_onsets} in {scores.seconds / 60:.1f} min; "
        f"revisions per gesture: {scores.revisions / max(scores.gestures, 1):.2f}"
    )
    n, seconds = quiet_false_onsets(detector, seed, test_ids, args.quiet_minutes)
    print(
        f"false onsets, no-contact background: {n} in {seconds / 60:.0f} min "
        f"= {n / (seconds / 600):.2f} per 10 min"
    )
    if args.arm_minutes > 0:
        n, seconds = arm_false_onsets(detector, seed, args.arm_minutes)
        print(
            f"false onsets, simulated UR5e moving (compensated): {n} in {seconds / 60:.0f} min "
            f"= {n / (seconds / 600):.2f} per 10 min"
        )


if __name__ == "__main__":
    main()
