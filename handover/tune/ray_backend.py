"""The same sweep on a Ray cluster (``handover tune --ray ADDRESS``; optional extra ``ray``).

Each task is the same work unit as in the local worker processes (one person for every
candidate, or one (candidate, person) pair with ``--exact``: :func:`handover.tune.sweep.run_unit`),
a pure function of its arguments, and the results are sorted the same way, so the same seed
gives identical results on a cluster. Every Ray worker needs this project
installed (or shipped with a ``runtime_env``). Ray is imported only here, only when asked.
"""

from __future__ import annotations

from collections.abc import Callable
from types import ModuleType
from typing import Any

from handover.errors import UserError
from handover.tune.sweep import EpisodeResult, SweepJob, run_unit, sort_results

INSTALL_HINT = "pip install 'haptic-handover[ray]'"


def require_ray() -> ModuleType:
    """The ``ray`` module, or a UserError (one line, exit 2) saying how to install it."""
    try:
        import ray
    except ImportError:
        raise UserError(f"--ray needs Ray, which is not installed: {INSTALL_HINT}") from None
    return ray


def _ray_task(job: SweepJob, candidate: int | None, index: int) -> list[EpisodeResult]:
    from handover.tune import shared

    shared.FORK_REFERENCES = False  # a Ray worker's threads: no os.fork in it
    return run_unit(job, (candidate, index))


def run_ray(
    address: str, job: SweepJob, progress: Callable[[int], None] | None = None
) -> list[EpisodeResult]:
    """Run every task of ``job`` on the Ray cluster at ``address`` (``auto``, ``ray://host:port``
    or ``local`` for a one-machine Ray); results sorted by (candidate, index)."""
    ray = require_ray()
    ray.init(address=None if address == "local" else address, ignore_reinit_error=True)
    try:
        remote = ray.remote(num_cpus=1)(_ray_task)
        job_ref = ray.put(job)
        pending: list[Any] = [remote.remote(job_ref, c, i) for c, i in job.units()]
        results: list[EpisodeResult] = []
        while pending:
            # Whatever finished within a second (waiting for one ref at a time is quadratic).
            done, pending = ray.wait(pending, num_returns=len(pending), timeout=1.0)
            if done:
                for unit_results in ray.get(done):
                    results.extend(unit_results)
                if progress is not None:
                    progress(len(results))
    finally:
        ray.shutdown()
    return sort_results(results)
