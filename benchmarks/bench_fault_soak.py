"""Fault soak: takers of the population, each episode with one random injected fault.

Every sensor fault kind (nan, stale, saturate, spike, bias_jump, dropout), loop overruns and
an exception raised inside a stage (compensate, detect, move), at random delays after the
chart enters a random state (releasing and verify included) and for random durations
(:mod:`handover.world.fault_injection`). Each episode writes its log and summary, which are
read back and removed. Prints, over all episodes: drops; gripper open commands issued while
a fault the safety rules must catch was acting, or after the chart reached its fault state
or a safe stop (must be 0); such faults that ended in neither (must be 0); the tolerated
disturbances (short spikes and freezes, small bias steps) and their drops (must be 0); the
faults between the two; logs unreadable afterwards (must be 0); the machine's load.

    .venv/bin/python benchmarks/bench_fault_soak.py [--episodes 2000] [--seed 13] [--workers 2]
        [--stop-after S]

``--stop-after S`` ends each episode S seconds (episode time) after its fault was injected
(every rule acts within a few cycles, a drop within a fraction of a second): a shorter soak
of the same faults. Without it every episode runs to its end.

SIGINT or SIGTERM stops it early: the episodes under way finish, and the report covers the
episodes done.
"""

from __future__ import annotations

import argparse
import collections
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from handover.errors import EpisodeFileError
from handover.record.reader import read_episode
from handover.tune.population import Population, load_population
from handover.world.fault_injection import soak_episode

_POPULATION: Population | None = None
_ROOT: Path | None = None
_STOP_AFTER_S: float | None = None


def _init(root: Path, stop_after_s: float | None = None) -> None:
    global _POPULATION, _ROOT, _STOP_AFTER_S
    _POPULATION, _ROOT, _STOP_AFTER_S = load_population(None), root, stop_after_s
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides; episodes run out


def run_one(task: tuple[int, int]) -> dict[str, Any]:
    """One faulty episode: its fault, verdict and whether its log read back complete."""
    index, seed = task
    assert _POPULATION is not None and _ROOT is not None
    out = _ROOT / f"{index:05d}"
    fault, verdict, summary = soak_episode(_POPULATION, index, seed, out, _STOP_AFTER_S)
    problem = None
    try:
        log = read_episode(out / "episode.mcap")
        if log.end is not None or log.summary.get("outcome") != summary["outcome"]:
            problem = log.end or "no summary in the log"
    except EpisodeFileError as exc:
        problem = str(exc)
    shutil.rmtree(out, ignore_errors=True)
    return {
        "index": index,
        "fault": fault,
        "verdict": verdict,
        "outcome": summary["outcome"],
        "fault_reason": summary.get("fault_reason"),
        "log_problem": problem,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=13, help="the takers' seed")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--stop-after", type=float, default=None, metavar="S", help="end S s after the fault"
    )
    args = parser.parse_args()
    load_before = os.getloadavg()
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    root = Path(tempfile.mkdtemp(prefix="fault-soak-"))
    start = time.perf_counter()
    rows: list[dict[str, Any]] = []
    context = multiprocessing.get_context("forkserver")
    tasks = [(i, args.seed) for i in range(args.episodes)]
    stopped = False
    # SIGINT or SIGTERM ends the soak early with the report of the episodes done.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    pool = ProcessPoolExecutor(args.workers, context, _init, (root, args.stop_after))
    try:  # an executor's workers may start processes of their own (each log's writer)
        futures = [pool.submit(run_one, task) for task in tasks]
        for future in as_completed(futures):
            row = future.result()
            rows.append(row)
            v = row["verdict"]
            if v.unsafe_opens or v.missed or v.dropped or row["log_problem"]:
                print(
                    f"  episode {row['index']}: {row['fault'].label()} -> "
                    f"{row['outcome']} ({v.final_state}; {row['fault_reason']}); "
                    f"unsafe opens {v.unsafe_opens}, missed {v.missed}, "
                    f"log {row['log_problem']}",
                    flush=True,
                )
            if len(rows) % 100 == 0:
                print(
                    f"  {len(rows)}/{args.episodes} episodes, {time.perf_counter() - start:.0f} s",
                    flush=True,
                )
    except KeyboardInterrupt:
        stopped = True
        print(f"  stopped by a signal after {len(rows)} episodes", flush=True)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        shutil.rmtree(root, ignore_errors=True)
    wall_s = time.perf_counter() - start
    load_after = os.getloadavg()
    _report(rows, args, wall_s, load_before, load_after, commit, stopped)


def _report(
    rows: list[dict[str, Any]],
    args: argparse.Namespace,
    wall_s: float,
    load_before: tuple[float, float, float],
    load_after: tuple[float, float, float],
    commit: str,
    stopped: bool = False,
) -> None:
    injected = [r for r in rows if r["verdict"].injected]
    by_class: dict[str, list[dict[str, Any]]] = collections.defaultdict(list)
    for r in injected:
        d = r["verdict"].detect
        by_class["must detect" if d else "tolerated" if d is False else "between"].append(r)
    per_kind = collections.Counter(r["fault"].kind for r in injected)
    per_state = collections.Counter(str(r["fault"].state) for r in injected)
    length = "whole episodes"
    if args.stop_after is not None:
        length = f"each ended {args.stop_after:g} s after its fault"
    print(
        f"\nfault soak: {len(rows)} episodes of takers seed {args.seed}"
        f"{f' (stopped early, of {args.episodes})' if stopped else ''} "
        f"({time.strftime('%Y-%m-%d')}, commit {commit}), {args.workers} workers, "
        f"{length}, "
        f"{wall_s / 60:.1f} min; load average {load_before[0]:.1f} before, "
        f"{load_after[0]:.1f} after (1 min), {load_after[2]:.1f} (15 min)"
    )
    print(f"faults injected: {len(injected)} (the rest never reached their state)")
    print("  per kind: " + ", ".join(f"{k} {n}" for k, n in sorted(per_kind.items())))
    print("  per state: " + ", ".join(f"{k} {n}" for k, n in sorted(per_state.items())))
    print(f"drops: {sum(r['verdict'].dropped for r in rows)} of {len(rows)} episodes")
    print(
        "gripper open commands while a must-detect fault acted or after a fault/stop state: "
        f"{sum(r['verdict'].unsafe_opens for r in rows)}"
    )
    for name in ("must detect", "tolerated", "between"):
        group = by_class[name]
        outcomes = collections.Counter(r["outcome"] for r in group)
        finals = collections.Counter(r["verdict"].final_state for r in group)
        drops = sum(r["verdict"].dropped for r in group)
        line = (
            f"{name}: {len(group)} faults; drops {drops}; outcomes "
            f"{dict(sorted(outcomes.items()))}; final states {dict(sorted(finals.items()))}"
        )
        if name == "must detect":
            line += "; ended in neither the fault state nor a safe stop: "
            line += f"{sum(r['verdict'].missed for r in group)}"
        if name == "tolerated":
            line += (
                f"; open commands during one: {sum(r['verdict'].tolerated_opens for r in group)}"
            )
        print(line)
    print(f"logs unreadable or incomplete afterwards: {sum(bool(r['log_problem']) for r in rows)}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
