"""The sweep: every candidate release-gate setting against the same sampled people.

A candidate is one setting of (min_load_share, min_pull_n, dwell_s, grace_s, min_lift_n)
applied to the base controller configuration with ``dataclasses.replace``; the default
candidates are the full grid of :class:`SearchGrid`. The person is sampled from the
population by (seed, index); each (candidate, person) pair's result is what
:func:`handover.episode.run_episode` (no files) says of that episode, and only a compact
:class:`EpisodeResult` travels back.

By default one work unit is one person: :func:`handover.tune.shared.run_person` serves every
candidate from shared reference episodes (one per grace value at most) and runs a full
episode only for a candidate they do not determine; the results are the same as one full
episode per pair, which ``exact`` (``handover tune --exact``) still runs (:func:`run_task`).
Units run in worker processes (``multiprocessing``, forkserver or spawn context, one torch
thread each) or on a Ray cluster; either way every result is a pure function of (candidate,
seed, index), and results are sorted by (candidate, index), so the number of workers never
changes a result.
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

from behaviors.config import ControllerConfig, GateThresholds, GestureTiming
from handover.config import FieldError, from_mapping, load_toml
from handover.tune.population import Population, sample_mapping
from handover.tune.presentation import mapping_scenario, presentation_mapping
from handover.world.scenario import Scenario

#: The gate's own defaults, for the fast take's fields a candidate does not set.
_GATE_DEFAULTS = GateThresholds()


@dataclass(frozen=True)
class Thresholds:
    """One candidate setting of the release gate and the gesture grace time."""

    min_load_share: float  # [1] share of the payload's weight the person carries
    min_pull_n: float  # [N] horizontal pull away from the robot
    dwell_s: float  # [s] how long the condition must hold
    grace_s: float  # [s] after a grab offset: no new contact within it = let go
    min_lift_n: float = 1.0  # [N] the carried share must also weigh this much (light objects)
    fast_rise_n: float = _GATE_DEFAULTS.fast_rise_n  # [N] the fast take's rise ...
    fast_window_s: float = _GATE_DEFAULTS.fast_window_s  # [s] ... over this long (0: off)

    def __post_init__(self) -> None:
        # Same ranges as the controller's own checks (raises ParameterError naming the field).
        GateThresholds(
            self.min_load_share,
            self.min_pull_n,
            self.dwell_s,
            self.min_lift_n,
            fast_rise_n=self.fast_rise_n,
            fast_window_s=self.fast_window_s,
        )
        GestureTiming(self.grace_s)

    def apply(self, config: ControllerConfig) -> ControllerConfig:
        """``config`` with these thresholds."""
        gate = replace(
            config.gate,
            min_load_share=self.min_load_share,
            min_pull_n=self.min_pull_n,
            dwell_s=self.dwell_s,
            min_lift_n=self.min_lift_n,
            fast_rise_n=self.fast_rise_n,
            fast_window_s=self.fast_window_s,
        )
        return replace(config, gate=gate, gestures=replace(config.gestures, grace_s=self.grace_s))

    def as_dict(self) -> dict[str, float]:
        """The seven values by name (the JSON ``thresholds`` object)."""
        return {k: float(v) for k, v in asdict(self).items()}

    def label(self) -> str:
        """A short readable name, e.g. ``share 0.30 | pull 3.0 N | dwell 60 ms | grace 200 ms
        | lift 1.0 N | fast 0.62 N in 40 ms``."""
        return (
            f"share {self.min_load_share:.2f} | pull {self.min_pull_n:.1f} N | "
            f"dwell {self.dwell_s * 1000:.0f} ms | grace {self.grace_s * 1000:.0f} ms | "
            f"lift {self.min_lift_n:.1f} N | fast {self.fast_rise_n:.2f} N in "
            f"{self.fast_window_s * 1000:.0f} ms"
        )

    @classmethod
    def of(cls, config: ControllerConfig) -> Thresholds:
        """The thresholds a configuration uses."""
        g = config.gate
        return cls(
            g.min_load_share,
            g.min_pull_n,
            g.dwell_s,
            config.gestures.grace_s,
            g.min_lift_n,
            g.fast_rise_n,
            g.fast_window_s,
        )


#: The grid's dimensions, in the candidates' order.
GRID_FIELDS = (
    "min_load_share",
    "min_pull_n",
    "dwell_s",
    "grace_s",
    "min_lift_n",
    "fast_rise_n",
    "fast_window_s",
)
#: The dimensions a grid may leave empty: the base configuration's own value then.
_BASE_FIELDS = ("fast_rise_n", "fast_window_s")


@dataclass(frozen=True)
class SearchGrid:
    """The candidates: every combination of these values (2 x 2 x 2 x 2 x 2 = 32 by default,
    around the shipped 0.1 / 3 N / 20 ms / 200 ms / 2 N: each of its five values with one
    neighbour, so the shipped gate is one of them). Grace has changed no result by more than
    a millisecond in any sweep, but every grace value costs its own reference episode for the
    fifth of the takers whose grab lapses: with the shipped value in the grid those need two,
    not three (``current`` no longer adds one). ``min_lift_n`` is there for light
    objects: a 0.1 kg object carried whole weighs 0.98 N, and a firm grip's wobble lifts a
    light object by 1-2 N; takers the robot holds on to tug (the population's ``p_insist``),
    so a 2 N floor costs few kept handovers (docs/tuning.md). The fast take's rise and window
    (``fast_rise_n``, ``fast_window_s``) are the base configuration's unless a grid names
    values (empty: the configuration's)."""

    min_load_share: tuple[float, ...] = (0.1, 0.2)
    min_pull_n: tuple[float, ...] = (2.5, 3.0)
    dwell_s: tuple[float, ...] = (0.02, 0.04)
    grace_s: tuple[float, ...] = (0.2, 0.3)
    min_lift_n: tuple[float, ...] = (1.5, 2.0)
    fast_rise_n: tuple[float, ...] = ()
    fast_window_s: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for name in GRID_FIELDS:
            values = getattr(self, name)
            if not values and name not in _BASE_FIELDS:
                raise FieldError(name, values, "expected at least one value")
            if len(set(values)) != len(values):
                raise FieldError(name, values, "values repeat")
        self.candidates()  # every value within the controller's ranges

    def candidates(self, base: ControllerConfig | None = None) -> list[Thresholds]:
        """The grid's candidates, in a fixed order (share, pull, dwell, grace, lift, fast
        rise, fast window); an empty dimension takes ``base``'s value (the gate's default
        without a base)."""
        gate = base.gate if base is not None else _GATE_DEFAULTS
        dims = [getattr(self, name) or (getattr(gate, name),) for name in GRID_FIELDS]
        return [Thresholds(*combo) for combo in itertools.product(*dims)]


def with_current(
    candidates: list[Thresholds], base: ControllerConfig
) -> tuple[tuple[Thresholds, ...], int]:
    """The candidates plus ``base``'s own thresholds (last, when the grid does not hold them),
    and the index of ``base``'s: every sweep also measures the configuration run now, so a
    report can say what it does against the recommendation (the cost is per taker, not per
    candidate: one more candidate costs almost nothing)."""
    current = Thresholds.of(base)
    if current in candidates:
        return tuple(candidates), candidates.index(current)
    return (*candidates, current), len(candidates)


def load_grid(path: Path, base: ControllerConfig) -> SearchGrid:
    """The candidate grid of a ``--grid`` file; a dimension the file leaves out keeps
    ``base``'s single value. Errors name the file and the field."""
    shipped = Thresholds.of(base)
    data = {name: [getattr(shipped, name)] for name in GRID_FIELDS} | load_toml(path)
    return from_mapping(SearchGrid, data, source=str(path))


@dataclass(frozen=True)
class SweepJob:
    """Everything a worker needs: what to sample, the base configuration, the candidates."""

    population: Population
    base_config: ControllerConfig
    candidates: tuple[Thresholds, ...]
    episodes: int
    seed: int
    exact: bool = False  # every (candidate, person) pair its own full episode
    #: Run the sampled takers' episodes from home (acquire, transport) instead of their
    #: presentation episodes (handover.tune.presentation).
    from_home: bool = False

    def mapping(self, index: int) -> dict[str, Any]:
        """Person ``index``'s scenario mapping as this job runs it."""
        mapping = sample_mapping(self.population, index, self.seed)
        return mapping if self.from_home else presentation_mapping(mapping, self.population)

    def scenario(self, index: int) -> Scenario:
        """Person ``index``'s scenario as this job runs it (validated like a file)."""
        return mapping_scenario(self.mapping(index), f"{self.population.name}[{index}]")

    def tasks(self) -> list[tuple[int, int]]:
        """(candidate, person) pairs, person-major so partial progress covers all candidates."""
        return [(c, i) for i in range(self.episodes) for c in range(len(self.candidates))]

    def units(self) -> list[tuple[int | None, int]]:
        """The work units: (candidate, person) pairs when ``exact``, else one unit per person
        (candidate None) that serves every candidate from shared reference episodes."""
        if self.exact:
            return [(c, i) for c, i in self.tasks()]
        return [(None, i) for i in range(self.episodes)]


@dataclass(frozen=True)
class EpisodeResult:
    """What the sweep keeps of one episode (times are episode times [s], None if absent)."""

    candidate: int
    index: int
    scenario: str
    expect: str
    outcome: str  # released | dropped | kept | fault
    t_take_start: float | None  # the person's take (load or pull) began
    t_release_cmd: float | None  # the controller commanded the gripper open
    t_released: float | None  # the gripper had fully opened
    release_latency_s: float | None  # t_release_cmd - t_take_start (as the demo defines it)
    fault_reason: str | None
    #: How it was found: ``episode`` (its own full episode), ``reference`` (the reference
    #: episode of its grace value) or ``shared`` (the reference of another grace value).
    source: str = field(default="episode", compare=False)

    @property
    def false_release(self) -> bool:
        """Released before any load transfer: during a tap, touch, slip, an empty grab."""
        if self.t_release_cmd is None:
            return False
        return self.t_take_start is None or self.t_release_cmd < self.t_take_start

    @property
    def kept_wrongly(self) -> bool:
        """Never released though the person took hold and pulled or took the load."""
        return self.outcome == "kept" and self.expect == "released"

    @property
    def failed(self) -> bool:
        """The outcome differs from what a correct controller does, or the release was false."""
        return self.outcome != self.expect or self.false_release


def run_task(
    job: SweepJob, candidate: int, index: int, scenario: Scenario | None = None
) -> EpisodeResult:
    """Episode ``index`` with candidate ``candidate``: a pure function of its arguments
    (``scenario``: this person instead of the job's person ``index``)."""
    from handover.episode import EpisodeOptions, run_episode

    if scenario is None:
        scenario = job.scenario(index)
    config = job.candidates[candidate].apply(job.base_config)
    summary = run_episode(scenario, EpisodeOptions(controller=config, write=False, progress=False))
    return EpisodeResult(
        candidate=candidate,
        index=index,
        scenario=scenario.name,
        expect=scenario.expect,
        outcome=str(summary["outcome"]),
        t_take_start=summary["t_take_start"],
        t_release_cmd=summary["t_release_cmd"],
        t_released=summary["t_released"],
        release_latency_s=summary["release_latency_s"],
        fault_reason=summary.get("fault_reason"),
    )


def run_unit(job: SweepJob, unit: tuple[int | None, int]) -> list[EpisodeResult]:
    """The results of one work unit of :meth:`SweepJob.units`: a pure function of its
    arguments, the same results either way (handover.tune.shared)."""
    candidate, index = unit
    if candidate is not None:
        return [run_task(job, candidate, index)]
    from handover.tune.shared import run_person

    return run_person(job, index)


# -- local worker processes ----------------------------------------------------------------
_JOB: SweepJob | None = None


def _init_worker(job: SweepJob) -> None:
    global _JOB
    _JOB = job  # threads: each episode's build_loop holds numpy's BLAS (and torch) to one
    # A Ctrl-C reaches the whole process group: the parent alone stops the sweep (it ends
    # the pool, and no report is written), without a traceback from every worker.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _worker_unit(unit: tuple[int | None, int]) -> list[EpisodeResult]:
    assert _JOB is not None
    return run_unit(_JOB, unit)


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def run_local(
    job: SweepJob, workers: int, progress: Callable[[int], None] | None = None
) -> list[EpisodeResult]:
    """Run every task of ``job`` in ``workers`` processes; results sorted by (candidate, index).

    ``progress(n_done)`` is called after each finished unit with the episodes done so far.
    """
    if workers < 1:
        raise ValueError("workers must be >= 1")
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
    units = job.units()
    results: list[EpisodeResult] = []
    with context.Pool(min(workers, len(units)), _init_worker, (job,)) as pool:
        for unit_results in pool.imap_unordered(_worker_unit, units, chunksize=1):
            results.extend(unit_results)
            if progress is not None:
                progress(len(results))
    return sort_results(results)


def sort_results(results: Iterable[EpisodeResult]) -> list[EpisodeResult]:
    """Results in (candidate, index) order, whatever order they finished in."""
    return sorted(results, key=lambda r: (r.candidate, r.index))


def by_candidate(results: list[EpisodeResult], n_candidates: int) -> Iterator[list[EpisodeResult]]:
    """The results of each candidate in turn (sorted input)."""
    for c in range(n_candidates):
        yield [r for r in results if r.candidate == c]


class ProgressBar:
    """``tune: [#####.....] 120/400 episodes  1.9 ep/s  eta 2m27s`` on stderr.

    On a terminal the line redraws in place; otherwise a line every 10 %. Only what is shown
    reads the wall clock; no result depends on it.
    """

    def __init__(self, total: int, stream: TextIO | None = None, width: int = 30) -> None:
        self.total = max(1, total)
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self._tty = self.stream.isatty()
        self._start = time.perf_counter()
        self._next_decile = 1

    def __call__(self, done: int) -> None:
        frac = done / self.total
        if not self._tty and done < self.total and frac * 10 < self._next_decile:
            return
        self._next_decile = int(frac * 10) + 1
        elapsed = time.perf_counter() - self._start
        rate = done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - done) / rate if rate > 0 else 0.0
        bar = "#" * int(frac * self.width)
        line = (
            f"tune: [{bar:<{self.width}}] {done}/{self.total} episodes  "
            f"{rate:.2f} ep/s  eta {_duration(eta)}"
        )
        if self._tty:
            self.stream.write("\r" + line + ("\n" if done >= self.total else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def _duration(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s"
