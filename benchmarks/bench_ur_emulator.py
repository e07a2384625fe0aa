"""Every shipped scenario through ur-rtde against the UR controller emulator, beside the
in-process simulation.

For each scenario: the in-process episode (what ``handover demo --scenario S --json``
reports), then the same scenario on the real-arm path: ``handover demo --backend ur`` through
the real ur-rtde 1.6.5 (RTDEReceiveInterface, RTDEControlInterface and its control script,
the Robotiq URCap socket) against one emulator (``handover ur-emulator``) in a child process,
which loads each scenario in turn through its dashboard (``load``). Prints both outcomes (the
controller's own verdict on the real-arm path, and what the emulator's ground truth says
happened to the object) and both release latencies (in-process: the simulator's truth; the
emulator's: the gripper's open command minus the person's take start, both in its world
time), the difference, and the emulator's stalls. Checks: outcomes equal, latencies within
50 ms; exits 1 otherwise.

The emulator's wrist sensor draws other noise than the in-process episode (its world ticks
before the client connects, the Robotiq round trips shift every later step), and the
release gate's decision moves with the noise by tens of milliseconds. So the table also
shows the in-process latency's range over ``--noise N`` other noise realizations of the
same scenario (the same person, object and seed; only the simulator's generator changed):
the emulator's latency belongs in that range.

    .venv/bin/python benchmarks/bench_ur_emulator.py [--scenario NAME ...] [--free-run]
        [--host 127.0.0.31] [--realtime-priority 20]

The emulator runs in lockstep with the client's servo stream by default (``--free-run``:
its own clock only, as a real controller's; on a loaded machine the stalls then disturb the
arm). Wall time: each scenario takes its episode's length plus a few seconds of connecting.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from handover.emulator.emulator import EmulatorConfig
from handover.emulator.process import EmulatorProcess
from handover.emulator.truth_log import episodes
from handover.episode import EpisodeOptions, run_episode
from handover.real_run import run_real
from handover.world import sim_world
from handover.world.scenario import load_scenario, shipped_scenarios
from robot.ur_preflight import emulator_program

LATENCY_TOLERANCE_S = 0.05


def _in_process(name: str) -> dict[str, Any]:
    return run_episode(load_scenario(name), EpisodeOptions(write=False, progress=False))


@contextlib.contextmanager
def _other_noise(k: int) -> Iterator[None]:
    """In-process episodes whose simulator draws from generator ``k`` (the person's as it is)."""
    own = sim_world.episode_rngs

    def rngs(scenario: Any) -> tuple[np.random.Generator, np.random.Generator]:
        _, person = own(scenario)
        return np.random.default_rng([scenario.seed, 7919, k]), person

    sim_world.episode_rngs = rngs
    try:
        yield
    finally:
        sim_world.episode_rngs = own


def _noise_band(name: str, n: int) -> list[float]:
    latencies = []
    for k in range(1, n + 1):
        with _other_noise(k):
            latency = _in_process(name)["release_latency_s"]
        if latency is not None:
            latencies.append(latency)
    return latencies


def _through_emulator(
    emulator: EmulatorProcess, name: str, host: str, work: Path, priority: int
) -> dict[str, Any]:
    problem = emulator.call("load", emulator_program(name))
    if problem is not None:
        raise RuntimeError(f"the emulator could not load {name}: {problem}")
    ur_config = work / "ur.toml"
    ur_config.write_text(f"[ur]\nrealtime_priority = {priority}\n")
    args = argparse.Namespace(
        scenario=name,
        config=None,
        ur_config=ur_config,
        robot_ip=host,
        out=work / f"ur-{name}",
        json=True,
    )
    wall = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        run_real(args)
    wall = time.perf_counter() - wall
    summary = json.loads((work / f"ur-{name}" / "summary.json").read_text())
    summary["wall_s"] = wall
    return summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", action="append", default=None, help="only these")
    parser.add_argument("--host", default="127.0.0.31", help="the emulator's loopback address")
    parser.add_argument("--free-run", action="store_true", help="the emulator's clock only")
    parser.add_argument(
        "--noise", type=int, default=5, help="in-process noise realizations for the range"
    )
    parser.add_argument(
        "--realtime-priority",
        type=int,
        default=20,
        help="SCHED_FIFO priority of the emulator (the client gets half; 0: off)",
    )
    args = parser.parse_args()
    names = args.scenario or shipped_scenarios()
    work = Path(tempfile.mkdtemp(prefix="bench-ur-emulator-"))
    config = EmulatorConfig(
        host=args.host,
        scenario=names[0],
        out_dir=work / "emulator",
        lockstep=not args.free_run,
        realtime_priority=args.realtime_priority,
    )
    rows = []
    with EmulatorProcess(config) as emulator:
        print(emulator.description, file=sys.stderr)
        for name in names:
            inproc = _in_process(name)
            band = _noise_band(name, args.noise) if inproc["release_latency_s"] else []
            try:
                ur = _through_emulator(emulator, name, args.host, work, args.realtime_priority // 2)
            except Exception as exc:  # report it in the table, go on with the next one
                ur = {"outcome": "error", "fault_reason": f"{type(exc).__name__}: {exc}"}
                ur["wall_s"] = 0.0
            truth = episodes(work / "emulator" / "truth.jsonl")[-1]
            stalls = sum(1 for e in truth.events if e["event"] == "stall")
            rows.append((name, inproc, ur, truth, stalls, band))
            print(f"{name}: done ({ur['wall_s']:.0f} s)", file=sys.stderr)
    header = (
        f"{'scenario':18s} {'expect':9s} {'in-process':11s} {'ur-rtde':9s} {'emu truth':10s} "
        f"{'lat sim ms':>10s} {'other noise':>11s} {'lat emu ms':>10s} {'diff ms':>8s} "
        f"{'stalls':>6s}  check"
    )
    print(header)
    print("-" * len(header))
    failed = 0
    for name, inproc, ur, truth, stalls, band in rows:
        lat_sim = inproc["release_latency_s"]
        lat_emu = truth.release_latency_s
        same = inproc["outcome"] == ur["outcome"]
        if ur["outcome"] == "released":
            same = same and truth.outcome == "released"
        diff = None
        if lat_sim is not None and lat_emu is not None:
            diff = (lat_emu - lat_sim) * 1e3
            same = same and abs(diff) <= LATENCY_TOLERANCE_S * 1e3
        elif (lat_sim is None) != (lat_emu is None):
            same = False
        failed += not same

        def ms(v: float | None) -> str:
            return "-" if v is None else f"{v * 1e3:.0f}"

        spread = f"{ms(min(band))}-{ms(max(band))}" if band else "-"
        print(
            f"{name:18s} {inproc['expected']:9s} {inproc['outcome']:11s} {ur['outcome']:9s} "
            f"{truth.outcome:10s} {ms(lat_sim):>10s} {spread:>11s} {ms(lat_emu):>10s} "
            f"{'-' if diff is None else f'{diff:+.0f}':>8s} {stalls:>6d}  "
            f"{'ok' if same else 'DIFFERS'}"
        )
        if ur["outcome"] in ("fault", "error"):
            print(f"{'':18s} {ur['outcome']}: {ur.get('fault_reason')}")
    print(
        f"\n{len(rows) - failed}/{len(rows)} scenarios match (outcome, latency within "
        f"{LATENCY_TOLERANCE_S * 1e3:.0f} ms); emulator in "
        f"{'free-running' if args.free_run else 'lockstep'} mode; logs in {work}"
    )
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
