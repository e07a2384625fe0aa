"""``handover tune --ray`` for real: a local Ray head on 127.0.0.1, the same sweep as the local
worker processes, identical results, and Ray's overhead per task.

Starts a one-machine Ray head (``ray start --head --node-ip-address 127.0.0.1``, two CPUs,
no dashboard), runs the same sweep (N takers of seed 7, the default 32 candidates) through
:func:`handover.tune.ray_backend.run_ray` at ``auto`` and through
:func:`handover.tune.sweep.run_local` with two workers, checks that the results are equal,
and prints both wall times and Ray's overhead per task: a Ray sweep's wall time minus the
local pool's, over the tasks (one task per taker). Stops the head at the end. Needs the
``ray`` extra (``pip install 'haptic-handover[ray]'``).
Usage: ``python benchmarks/bench_tune_ray.py [N]``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

from handover.episode import load_controller_config
from handover.tune.population import load_population
from handover.tune.ray_backend import require_ray, run_ray
from handover.tune.sweep import SearchGrid, SweepJob, run_local

SEED = 7


def ray_cli() -> str:
    """The ``ray`` command beside this interpreter."""
    return os.path.join(os.path.dirname(sys.executable), "ray")


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 16
    require_ray()
    base = load_controller_config(None)
    job = SweepJob(load_population(), base, tuple(SearchGrid().candidates(base)), n, SEED)
    head = [ray_cli(), "start", "--head", "--node-ip-address", "127.0.0.1", "--num-cpus", "2"]
    head += ["--include-dashboard", "false", "--disable-usage-stats"]
    subprocess.run(head, check=True, capture_output=True)
    try:
        os.environ["RAY_ADDRESS"] = "127.0.0.1:6379"
        start = time.perf_counter()
        on_ray = run_ray("auto", job)
        ray_s = time.perf_counter() - start
    finally:
        subprocess.run([ray_cli(), "stop", "--force"], check=False, capture_output=True)
    start = time.perf_counter()
    local = run_local(job, 2)
    local_s = time.perf_counter() - start
    print(f"{n} takers x {len(job.candidates)} candidates, load {os.getloadavg()}")
    print(f"results identical: {on_ray == local} ({len(local)} episodes)")
    print(f"local workers (2): {local_s:.1f} s wall; Ray (local head, 2 CPUs): {ray_s:.1f} s")
    print(f"Ray's overhead per task (one taker): {(ray_s - local_s) / n * 1000:.0f} ms")


if __name__ == "__main__":
    main()
