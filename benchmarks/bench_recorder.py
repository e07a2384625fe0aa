"""Cost of the episode recorder per 2 ms control cycle, and of reading a log back.

Writes a synthetic 20 s episode (10 000 cycles) with every topic the loop produces: the
500 Hz wrench/joint/cycle topics, detector hops every 10 cycles, a gate dict on every cycle
of the last 5 s, a truth dict every cycle (the simulator's worst case), a chart state change
every 2 s, gripper motion, and a few events and notes. Prints the per-cycle write time
(median, p99, max, and the mean, which carries the amortised chunk compression), the
process CPU time per cycle (robust when other jobs share the cores), the bytes per cycle,
and the read-back time. Budget: well under 200 us per cycle.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from handover.record.cycle import CycleRecord
from handover.record.reader import read_episode
from handover.record.writer import EpisodeRecorder
from perception.gestures import LABELS, Gesture, GestureEvent

N_CYCLES = 10_000
PERIOD_S = 0.002


def _records(rng: np.random.Generator) -> list[CycleRecord]:
    records = []
    states = ["idle", "acquire", "transport", "present", "release", "retreat"]
    for k in range(N_CYCLES):
        t_s = k * PERIOD_S
        probs = rng.dirichlet(np.ones(len(LABELS)))
        events: tuple[GestureEvent, ...] = ()
        if k % 2500 == 1000:
            events = (GestureEvent(t_s - 0.1, "onset", Gesture.GRAB, 0.9),)
        opening = min(1.0, max(0.0, (k - 8000) / 250.0))
        records.append(
            CycleRecord(
                t_s=t_s,
                q_rad=rng.normal(size=6),
                dq_rad_s=rng.normal(size=6),
                q_cmd_rad=rng.normal(size=6),
                wrench_raw_sensor=rng.normal(size=6),
                wrench_contact_sensor=rng.normal(size=6),
                force_contact_base_n=rng.normal(size=3),
                held_mass_kg=0.8,
                gripper="opening" if 0.0 < opening < 1.0 else ("open" if opening else "closed"),
                gripper_opening=opening,
                gripper_cmd_closed=k < 8000,
                compute_us=float(rng.uniform(80, 200)),
                chart_state=states[(k // 1000) % len(states)] if k % 1000 == 0 else None,
                probabilities=dict(zip(LABELS, probs.tolist(), strict=True))
                if k % 10 == 0
                else None,
                events=events,
                gate=(
                    {"load_share": 0.4, "force_n": 5.2, "gesture": "grab", "open": False}
                    if k >= 7500
                    else None
                ),
                truth={"grab": k > 6000, "load_share": 0.3, "pull_n": 0.0, "action": "grab"},
                notes=["presented"] if k == 6000 else [],
            )
        )
    return records


def _run(records: list[CycleRecord], path: Path, **mode: bool) -> dict[str, float]:
    """Write ``records`` with one recorder mode; the loop side's costs per cycle."""
    times_us: list[float] = []
    t_all = time.perf_counter()
    cpu_all = time.process_time()
    with EpisodeRecorder(path, **mode) as recorder:
        for record in records:
            t0 = time.perf_counter_ns()
            recorder.write(record)
            times_us.append((time.perf_counter_ns() - t0) / 1000.0)
        recorder.write_metadata({"summary": {"outcome": "released"}})
        cpu_loop_s = time.process_time() - cpu_all
    total_s = time.perf_counter() - t_all  # includes the close: the child finishing the file
    times_us.sort()
    n = len(records)
    return {
        "median": statistics.median(times_us),
        "p99": times_us[int(0.99 * n)],
        "max": times_us[-1],
        "cpu": 1e6 * cpu_loop_s / n,
        "wall": 1e6 * total_s / n,
    }


MODES = {
    "in-process, mcap add_message": {"background": False, "fast_append": False},
    "in-process, chunk append": {"background": False, "fast_append": True},
    "writer process (default)": {"background": True, "fast_append": True},
}


def main() -> None:
    records = _records(np.random.default_rng(0))
    print(f"cycles written: {len(records)} ({len(records) * PERIOD_S:.0f} s of episode)")
    print(
        "per cycle [us]; 'loop CPU' is the loop process's CPU time (robust to load), "
        "'wall' includes open and close"
    )
    print(f"{'mode':32s} {'median':>7s} {'p99':>7s} {'max':>8s} {'loop CPU':>9s} {'wall':>7s}")
    with tempfile.TemporaryDirectory() as tmp:
        results = {}
        for name, mode in MODES.items():
            path = Path(tmp) / f"{len(results)}.mcap"
            r = results[name] = _run(records, path, **mode)
            print(
                f"{name:32s} {r['median']:7.1f} {r['p99']:7.1f} {r['max']:8.1f} "
                f"{r['cpu']:9.1f} {r['wall']:7.1f}"
            )
        size_b = path.stat().st_size
        t0 = time.perf_counter()
        log = read_episode(path)
        read_s = time.perf_counter() - t0
    base = results["in-process, mcap add_message"]["cpu"]
    for name, r in results.items():
        print(f"loop CPU ratio to mcap add_message, {name}: {r['cpu'] / base:.2f}")
    print(f"file size: {size_b / 1e6:.2f} MB ({size_b / len(records):.0f} B/cycle)")
    print(f"read back: {read_s:.2f} s ({sum(log.topic_counts.values())} messages)")


if __name__ == "__main__":
    main()
