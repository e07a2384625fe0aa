"""The falsifier: an adaptive search for the takers a release rule drops an object for.

Random sampling finds a failure that happens to one taker in a few thousand only by luck.
``handover tune --falsify`` searches for such takers instead, within the population's own
ranges (``sim_configs/takers.toml``): a taker is the population's sampler fed with a vector
of :data:`DRAWS` uniform numbers in [0, 1] instead of its generator (:class:`UniformDraws`;
the k-th draw of the sampler is the k-th number), so every vector is a taker the population
could have drawn and a uniform vector is a plain sample of it. The search is the
cross-entropy method over that vector (:func:`search`): the first batch is plain samples;
after it each batch draws most of its vectors from a normal distribution per number fitted
to the lowest-margin takers found so far for one candidate in turn (clipped to [0, 1]) and
the rest as plain samples, so that it keeps looking everywhere too.

What it minimises is a continuous **margin** per (candidate, episode)
(:func:`episode_margin`): one minus how close the candidate's gate came to opening before
the person's take began (:func:`handover.tune.shared.closeness`, held for the dwell: 1 or
more where it opened). An episode that dropped the object (the gripper opened while the
person held none of it) or released before the take has a margin of at most 0: **unsafe**.
The gate's own reading of what the person held when it opened (the load share, or the pull
over ``min_pull_n``) is reported beside it (``GateReplay.held_at_release``) but does not
steer the search: after a take it only measures how fast the gate was.
Each episode is a presentation episode (handover.tune.presentation) whose
reference serves every falsified candidate at once (handover.tune.shared), so a budget of N
episodes evaluates each candidate N times.

The unsafe takers are written as scenario files (``falsify/cNN/NAME.toml`` beside that
candidate's ``controller.toml``), and the worst taker of each candidate as
``falsify/cNN/worst.toml``: ``handover demo --scenario FILE --config controller.toml``
replays them.
"""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from behaviors.config import ControllerConfig
from handover.tune.population import Population, sample_mapping
from handover.tune.presentation import mapping_scenario, presentation_mapping
from handover.tune.sweep import EpisodeResult, SweepJob, Thresholds

#: Uniform numbers per taker: more than the sampler draws for anyone (about 45 at most).
DRAWS = 64
#: Episodes evaluated together (one batch of the search; the worker pool runs it at once).
BATCH = 16
#: Share of each batch drawn from the fitted distribution (the rest: plain samples).
GUIDED_SHARE = 0.75
#: How many of the lowest margins found so far the distribution is fitted to.
ELITES = 8
#: The smallest standard deviation of a fitted number (keeps the search from collapsing).
MIN_STD = 0.03
#: Falsifier takers' indices start here: their simulator seeds differ from the sweep's.
INDEX_OFFSET = 1_000_000


class UniformDraws:
    """The sampler's generator replaced by given numbers: the k-th ``random()`` is
    ``u[k]``; past the end, numbers of a generator seeded with ``rest_seed``."""

    __slots__ = ("_u", "_k", "_rest")

    def __init__(self, u: np.ndarray, rest_seed: list[int]) -> None:
        self._u = [float(x) for x in u]
        self._k = 0
        self._rest = np.random.default_rng(rest_seed)

    def random(self) -> float:
        k = self._k
        self._k = k + 1
        if k < len(self._u):
            return self._u[k]
        return float(self._rest.random())


def taker_mapping(population: Population, u: np.ndarray, seed: int, index: int) -> dict[str, Any]:
    """The presentation-episode mapping of the taker the numbers ``u`` make (falsifier taker
    ``index`` of ``seed``: its name and simulator seed)."""
    draws = UniformDraws(np.clip(u, 0.0, 1.0), [seed, INDEX_OFFSET + index])
    mapping = sample_mapping(population, INDEX_OFFSET + index, seed, rng=draws)
    mapping["name"] = f"{population.name}-falsify-{seed}-{index:05d}"
    return presentation_mapping(mapping, population)


def episode_margin(result: EpisodeResult, replay: Any | None) -> float:
    """The margin of one candidate's episode (module docstring): one minus the gate's
    highest closeness before the take, at most 0 when unsafe (a drop, or a release before
    the take). ``replay``: the candidate's :class:`handover.tune.shared.GateReplay` with
    margins, or None (a candidate its own episode served: 0 if unsafe, else 1)."""
    margin = 1.0
    if replay is not None and replay.peak_before_take > -math.inf:
        margin = 1.0 - replay.peak_before_take
    if result.outcome == "dropped" or result.false_release:
        margin = min(margin, 0.0)
    return round(margin, 6)


@dataclass(frozen=True)
class Evaluation:
    """One falsifier episode: its taker's numbers and each candidate's result and margin."""

    index: int
    u: np.ndarray = field(repr=False)
    results: tuple[EpisodeResult, ...]
    margins: tuple[float, ...]

    def unsafe(self, candidate: int) -> bool:
        r = self.results[candidate]
        return r.outcome == "dropped" or r.false_release


@dataclass(frozen=True)
class FalsifyJob:
    """What a falsifier worker needs: the population, the configuration, the candidates."""

    population: Population
    base_config: ControllerConfig
    candidates: tuple[Thresholds, ...]
    seed: int

    def sweep_job(self) -> SweepJob:
        return SweepJob(self.population, self.base_config, self.candidates, 1, self.seed)


def evaluate(job: FalsifyJob, index: int, u: np.ndarray) -> Evaluation:
    """Falsifier taker ``index`` made of ``u``: every candidate's result and margin from one
    presentation episode's references (a pure function of its arguments)."""
    from handover.tune.shared import run_references

    mapping = taker_mapping(job.population, u, job.seed, index)
    scenario = mapping_scenario(mapping, mapping["name"])
    results, replays = run_references(job.sweep_job(), index, margin=True, scenario=scenario)
    margins = tuple(episode_margin(r, replays.get(r.candidate)) for r in results)
    return Evaluation(index, np.asarray(u, float), tuple(results), margins)


Evaluator = Callable[[list[tuple[int, np.ndarray]]], list[Evaluation]]


@dataclass(frozen=True)
class CandidateFindings:
    """What the search found for one candidate."""

    evaluated: int
    worst: Evaluation | None
    worst_margin: float
    unsafe: tuple[Evaluation, ...]

    def as_json(self) -> dict[str, Any]:
        return {
            "evaluated": self.evaluated,
            "worst_margin": self.worst_margin,
            "unsafe_found": len(self.unsafe),
        }


def search(
    n_candidates: int,
    budget: int,
    seed: int,
    run_batch: Evaluator,
    progress: Callable[[int], None] | None = None,
) -> list[Evaluation]:
    """The cross-entropy search (module docstring) over ``budget`` episodes; ``run_batch``
    evaluates a batch of (index, numbers) and returns their evaluations in any order.
    Returns every evaluation, by index. Deterministic for a seed: the batches' numbers
    depend only on the seed and the evaluations before them."""
    rng = np.random.default_rng([seed, 0xFA151F])
    done: list[Evaluation] = []
    turn = 0
    while len(done) < budget:
        size = min(BATCH, budget - len(done))
        guided = 0 if not done else int(round(GUIDED_SHARE * size))
        vectors = [rng.random(DRAWS) for _ in range(size - guided)]
        if guided:
            candidate = turn % n_candidates
            turn += 1
            ranked = sorted(done, key=lambda e: (e.margins[candidate], e.index))
            elites = np.array([e.u for e in ranked[:ELITES]])
            mean = elites.mean(axis=0)
            std = np.maximum(elites.std(axis=0), MIN_STD)
            for _ in range(guided):
                vectors.append(np.clip(rng.normal(mean, std), 0.0, 1.0))
        start = len(done)
        batch = [(start + k, v) for k, v in enumerate(vectors)]
        done.extend(sorted(run_batch(batch), key=lambda e: e.index))
        if progress is not None:
            progress(len(done))
    return done


def findings(evaluations: list[Evaluation], n_candidates: int) -> list[CandidateFindings]:
    """Per candidate: how many episodes evaluated it, its worst taker and margin, and every
    unsafe taker, by index."""
    out = []
    for c in range(n_candidates):
        worst = min(evaluations, key=lambda e: (e.margins[c], e.index), default=None)
        out.append(
            CandidateFindings(
                evaluated=len(evaluations),
                worst=worst,
                worst_margin=worst.margins[c] if worst is not None else math.inf,
                unsafe=tuple(e for e in evaluations if e.unsafe(c)),
            )
        )
    return out


# -- local worker processes ----------------------------------------------------------------
_JOB: FalsifyJob | None = None


def _init_worker(job: FalsifyJob) -> None:
    global _JOB
    _JOB = job


def _worker(item: tuple[int, np.ndarray]) -> Evaluation:
    assert _JOB is not None
    return evaluate(_JOB, item[0], item[1])


def run_falsifier(
    job: FalsifyJob,
    budget: int,
    workers: int,
    progress: Callable[[int], None] | None = None,
) -> list[CandidateFindings]:
    """Search ``budget`` episodes for takers the job's candidates fail, in ``workers``
    processes (the results do not depend on their number); per candidate, its findings."""
    n = len(job.candidates)
    if workers <= 1:
        evaluations = search(
            n, budget, job.seed, lambda b: [evaluate(job, i, u) for i, u in b], progress
        )
        return findings(evaluations, n)
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
    with context.Pool(workers, _init_worker, (job,)) as pool:
        evaluations = search(
            n, budget, job.seed, lambda b: pool.map(_worker, b, chunksize=1), progress
        )
    return findings(evaluations, n)


def write_findings(
    out_dir: Path,
    job: FalsifyJob,
    names: list[str],
    found: list[CandidateFindings],
) -> dict[int, int]:
    """The unsafe takers of each candidate as ``out_dir/falsify/NAME/TAKER.toml`` and its
    worst as ``worst.toml``, beside its ``controller.toml``; returns the unsafe files
    written per candidate."""
    from handover.tune.artifacts import config_toml
    from handover.tune.population import scenario_toml

    counts: dict[int, int] = {}
    for c, f in enumerate(found):
        if f.worst is None:
            continue
        folder = out_dir / "falsify" / names[c]
        folder.mkdir(parents=True, exist_ok=True)
        thresholds = job.candidates[c]
        header = f"Candidate {names[c]} of handover tune --falsify: {thresholds.label()}"
        (folder / "controller.toml").write_text(
            config_toml(thresholds.apply(job.base_config), header)
        )
        for e in (*f.unsafe, f.worst):
            mapping = taker_mapping(job.population, e.u, job.seed, e.index)
            r = e.results[c]
            comment = (
                f"Falsifier taker {e.index} (seed {job.seed}) against {names[c]}: margin "
                f"{e.margins[c]:.3f}. Outcome {r.outcome} (expected {r.expect})"
                + (", released before any load transfer" if r.false_release else "")
                + ".\nReplay: handover demo --scenario THIS_FILE --config controller.toml"
            )
            name = "worst" if e is f.worst and e not in f.unsafe else mapping["name"]
            (folder / f"{name}.toml").write_text(scenario_toml(mapping, comment))
        if f.worst in f.unsafe:
            worst_mapping = taker_mapping(job.population, f.worst.u, job.seed, f.worst.index)
            (folder / "worst.toml").write_text(
                (folder / f"{worst_mapping['name']}.toml").read_text()
            )
        counts[c] = len(f.unsafe)
    return counts
