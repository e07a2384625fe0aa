"""``handover tune --ray`` for real: a local Ray head on 127.0.0.1, the same sweep as the local
worker processes, identical results, and Ray's overhead per task.

Starts a one-machine Ray head in this process on 127.0.0.1 (``ray.init`` with the node's
address on the loopback interface, two CPUs, no dashboard, no token authentication: nothing
but this machine reaches it), measures what Ray itself costs a task (200 empty tasks given
the sweep's job), runs the same sweep (N takers of seed 7, the default 32 candidates)
through :func:`handover.tune.ray_backend.run_ray` on that head and through
:func:`handover.tune.sweep.run_local` with two workers, checks that the results are equal,
and prints both wall times and the difference per task (one task per taker). Needs the
``ray`` extra (``pip install 'haptic-handover[ray]'``). Ray binds every interface it finds
whatever node address it is given, so run it where the loopback is the only one, a network
namespace of its own: ``unshare -n sh -c 'ip link set lo up; python
benchmarks/bench_tune_ray.py N'`` (as root).
Usage: ``python benchmarks/bench_tune_ray.py [N]``.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any

from handover.episode import load_controller_config
from handover.tune.population import load_population
from handover.tune.ray_backend import require_ray, run_ray
from handover.tune.sweep import SearchGrid, SweepJob, run_local

SEED = 7
LOOPBACK = "127.0.0.1"


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 16
    # A head on the loopback address that only this machine reaches: without the token a
    # cluster on a network needs (read when Ray is imported), and with ten minutes for its
    # agents to start (a busy two-core machine takes longer than Ray waits by default).
    os.environ["RAY_AUTH_MODE"] = "disabled"
    os.environ.setdefault("RAY_agent_register_timeout_ms", "600000")
    ray = require_ray()
    base = load_controller_config(None)
    job = SweepJob(load_population(), base, tuple(SearchGrid().candidates(base)), n, SEED)
    start = time.perf_counter()
    ray.init(num_cpus=2, include_dashboard=False, _node_ip_address=LOOPBACK)
    head_s = time.perf_counter() - start
    empty_s = empty_tasks(ray, job, 200)
    start = time.perf_counter()
    on_ray = run_ray("local", job)  # the head above (run_ray's init joins it; it shuts down)
    ray_s = time.perf_counter() - start
    start = time.perf_counter()
    local = run_local(job, 2)
    local_s = time.perf_counter() - start
    print(f"{n} takers x {len(job.candidates)} candidates, load {os.getloadavg()}")
    print(f"results identical: {on_ray == local} ({len(local)} episodes)")
    print(f"Ray head start: {head_s:.1f} s")
    print(f"local workers (2): {local_s:.1f} s wall; Ray (local head, 2 CPUs): {ray_s:.1f} s")
    print(f"Ray's overhead per task (one taker): {(ray_s - local_s) / n * 1000:.0f} ms")
    print(f"Ray's own cost per task (200 empty tasks given the job): {empty_s * 1000:.1f} ms")


def _empty(job: SweepJob) -> int:
    return job.episodes


def empty_tasks(ray: Any, job: SweepJob, count: int) -> float:
    """Wall time per task [s] of ``count`` tasks that take the sweep's job and do nothing:
    what Ray itself costs a task (scheduling, the job's transfer, the result's return)."""
    remote = ray.remote(num_cpus=1)(_empty)
    job_ref = ray.put(job)
    ray.get([remote.remote(job_ref) for _ in range(4)])  # the workers are up
    start = time.perf_counter()
    ray.get([remote.remote(job_ref) for _ in range(count)])
    return (time.perf_counter() - start) / count


if __name__ == "__main__":
    main()
