"""The tuner's shared reference episodes give every candidate exactly the result of its own
full episode: outcome, release command and opening to the cycle, latency, fault, metrics."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from behaviors.config import ControllerConfig, GateThresholds, SafetyLimits
from behaviors.controller import ControllerOutputs
from behaviors.release_gate import GRAVITY_M_S2, gate_condition
from handover.episode import EpisodeOptions, load_controller_config, run_episode
from handover.record.cycle import CycleRecord
from handover.tune.population import load_population, sample_scenario
from handover.tune.report import candidate_metrics
from handover.tune.shared import (
    GraceWatch,
    ReferenceRun,
    open_step,
    opening_delay_s,
    reference_config,
)
from handover.tune.sweep import SweepJob, load_grid, run_task, run_unit
from robot.backend import GripperState
from robot.sim.gripper import Gripper
from robot.sim.params import GripperParams

torch.set_num_threads(1)

#: Quick people who let go and grab again half of the time (grab lapses of 0.5-1 s, which
#: the two grace values below end differently) or leave after an empty grab.
POPULATION = """
name = "lapses"
[episode]
release_window_s = 2.0
settle_s = 1.0
[timing]
reach_s = { low = 0.4, high = 0.6 }
hesitation_s = { low = 0.3, high = 0.5 }
[payload]
mass_kg = { low = 0.3, high = 2.0 }
[first]
p_tap = 0.0
p_touch = 0.0
p_slip = 0.0
[grab]
p_regrab = 0.5
regrab_hold_s = { low = 0.4, high = 0.6 }
regrab_pause_s = { low = 0.3, high = 0.8 }
[take]
delay_s = { low = 0.1, high = 0.4 }
p_pull = 0.3
rise_s = { low = 0.2, high = 0.5 }
[leave]
p_no_show = 0.2
p_grab_only = 1.0
grab_hold_s = { low = 0.3, high = 0.6 }
[bump]
p_bump = 0.0
"""
#: Four candidates: a quick and a slow dwell, a grace shorter and one longer than the pauses.
GRID = """
min_load_share = [0.3]
min_pull_n = [3.0]
dwell_s = [0.03, 0.4]
grace_s = [0.1, 0.6]
"""
SEED = 11
PEOPLE = 4


@pytest.fixture(scope="module")
def job(tmp_path_factory: pytest.TempPathFactory) -> SweepJob:
    root = tmp_path_factory.mktemp("shared")
    (root / "lapses.toml").write_text(POPULATION)
    (root / "grid.toml").write_text(GRID)
    candidates = tuple(load_grid(root / "grid.toml", load_controller_config(None)).candidates())
    population = load_population(root / "lapses.toml")
    return SweepJob(population, load_controller_config(None), candidates, PEOPLE, SEED)


def test_shared_references_match_full_episodes(job: SweepJob) -> None:
    fast = [r for i in range(PEOPLE) for r in run_unit(job, (None, i))]
    full = [run_task(job, r.candidate, r.index) for r in fast]
    assert [(r.candidate, r.index) for r in fast] == [
        (c, i) for i in range(PEOPLE) for c in range(len(job.candidates))
    ]
    for f, e in zip(fast, full, strict=True):
        assert f == e, (f, e)  # every field: outcome, times to the cycle, latency, fault
    for c, thresholds in enumerate(job.candidates):
        mine = [r for r in fast if r.candidate == c]
        theirs = [r for r in full if r.candidate == c]
        assert candidate_metrics(thresholds, mine) == candidate_metrics(thresholds, theirs)
    # The sample is not trivial: releases and keeps; the long-grace candidates were served
    # by the short grace's reference for some people and needed their own for others.
    assert {"released", "kept"} <= {r.outcome for r in full}
    long_grace = {r.source for r in fast if job.candidates[r.candidate].grace_s == 0.6}
    assert {"shared", "reference"} <= long_grace


def test_a_forked_reference_serves_what_the_second_reference_serves(
    job: SweepJob, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The long grace's reference forked from the short grace's at a lapse (os.fork) gives
    the same results, found the same way, as that reference run from the start."""
    from handover.tune import shared

    served_by_fork: list[bool] = []
    collect = shared.ReferenceFork.collect

    def spy(fork: shared.ReferenceFork) -> None:
        collect(fork)
        served_by_fork.append(fork.result is not None)

    monkeypatch.setattr(shared.ReferenceFork, "collect", spy)
    forked = [r for i in range(PEOPLE) for r in run_unit(job, (None, i))]
    assert any(served_by_fork)  # some person's long-grace reference was a fork
    monkeypatch.setattr(shared, "FORK_REFERENCES", False)
    sequential = [r for i in range(PEOPLE) for r in run_unit(job, (None, i))]
    assert forked == sequential
    assert [r.source for r in forked] == [r.source for r in sequential]


#: Lifters of light-to-medium objects whose rise the fast take reads, with the fast take's
#: rise and window swept: the reference records the rise over 30 ms and rebuilds 50 ms's.
FAST_TAKE_POPULATION = """
name = "lifters"
[episode]
release_window_s = 1.5
[timing]
reach_s = { low = 0.4, high = 0.6 }
[payload]
mass_kg = { low = 0.2, high = 0.6 }
[first]
p_tap = 0.0
p_touch = 0.0
p_slip = 0.0
[grab]
p_regrab = 0.0
[take]
delay_s = { low = 0.2, high = 0.4 }
p_pull = 0.0
p_pull_and_load = 0.0
rise_s = { low = 0.3, high = 0.6 }
[leave]
p_no_show = 0.0
[bump]
p_bump = 0.0
"""
FAST_TAKE_GRID = """
min_lift_n = [3.0]
fast_rise_n = [0.3, 0.62]
fast_window_s = [0.03, 0.05]
"""


def test_shared_references_match_full_episodes_with_the_fast_take_swept(
    tmp_path: pytest.TempPathFactory,
) -> None:
    from pathlib import Path

    root = Path(str(tmp_path))
    (root / "lifters.toml").write_text(FAST_TAKE_POPULATION)
    (root / "grid.toml").write_text(FAST_TAKE_GRID)
    base = load_controller_config(None)
    candidates = tuple(load_grid(root / "grid.toml", base).candidates(base))
    assert {(t.fast_rise_n, t.fast_window_s) for t in candidates} == {
        (0.3, 0.03), (0.3, 0.05), (0.62, 0.03), (0.62, 0.05)
    }  # fmt: skip
    job = SweepJob(load_population(root / "lifters.toml"), base, candidates, 3, 4)
    fast = [r for i in range(3) for r in run_unit(job, (None, i))]
    full = [run_task(job, r.candidate, r.index) for r in fast]
    assert fast == full
    assert all(r.source != "episode" for r in fast)  # every one served by the reference
    # The window and the rise change when the gate opens: for some taker the sweep tells the
    # candidates apart.
    spread = [len({r.release_latency_s for r in fast if r.index == i}) for i in range(3)]
    assert max(spread) > 1


def test_exact_mode_runs_one_episode_per_pair(job: SweepJob) -> None:
    exact = SweepJob(job.population, job.base_config, job.candidates, 2, SEED, exact=True)
    assert exact.units() == exact.tasks()
    assert SweepJob(job.population, job.base_config, job.candidates, 2, SEED).units() == [
        (None, 0),
        (None, 1),
    ]


def test_a_grace_that_ends_a_lapse_differently_diverges_there() -> None:
    t = [k * 0.002 for k in range(200)]
    # Lapse entered at cycle 10; the reference's 0.1 s grace ends it at cycle 60.
    sent: list[tuple[str, ...]] = [()] * 200
    sent[10] = ("grab_ended",)
    sent[60] = ("grace_elapsed",)
    longer, same = GraceWatch(0.3, 0.1), GraceWatch(0.1, 0.1)
    shorter = GraceWatch(0.05, 0.1)
    for k in range(200):
        for watch in (longer, same, shorter):
            watch.feed(k, t[k], sent[k])
    assert longer.diverged_k == 60  # still lapsed where the reference went back to present
    assert shorter.diverged_k == 35  # back to present 25 cycles before the reference
    assert same.diverged_k is None
    # A regrab before either deadline: both paths leave on the grab event, no divergence.
    sent = [()] * 200
    sent[10], sent[30] = ("grab_ended",), ("grab",)
    watch = GraceWatch(0.3, 0.1)
    for k in range(200):
        watch.feed(k, t[k], sent[k])
    assert watch.diverged_k is None


def test_the_reference_gate_can_never_release() -> None:
    base = ControllerConfig()
    gate = reference_config(base, 0.25).gate
    assert reference_config(base, 0.25).gestures.grace_s == 0.25
    limit_n = SafetyLimits().force_limit_n  # any larger force faults before the gate runs
    max_lift_n = 3.0 * GRAVITY_M_S2  # the heaviest payload, all of it carried
    for share in np.linspace(0.0, 1.0, 11):
        for pull in (-limit_n, 0.0, limit_n):
            assert not gate_condition(True, float(share), max_lift_n, pull, gate)
    assert gate_condition(True, 1.0, max_lift_n, 0.0, GateThresholds())  # a real gate would


def test_the_reference_keeps_the_base_gates_other_fields() -> None:
    """The recorded gate inputs (the lift gained since the grab's onset, capped by
    ``onset_lift_cap_n``) must be the ones a candidate's own episode would compute."""
    base = ControllerConfig()
    base = replace(base, gate=replace(base.gate, onset_lift_cap_n=0.4, dwell_s=0.07))
    gate = reference_config(base, 0.25).gate
    assert gate.onset_lift_cap_n == 0.4 and gate.dwell_s == 0.07


def test_open_step_is_where_the_simulated_gripper_opens() -> None:
    params = GripperParams()
    period_s = 0.002
    for release_step in (1234, 2000, 2777):
        gripper = Gripper(params, np.random.default_rng(release_step))
        gripper.command(True, 0.0)
        gripper.step(1.0)
        gripper.command(False, release_step * period_s)
        rng = np.random.default_rng(release_step)
        rng.uniform(params.delay_min_s, params.delay_max_s)
        delay_s = float(rng.uniform(params.delay_min_s, params.delay_max_s))
        step = release_step + 1
        while gripper.step(step * period_s) is not GripperState.OPEN:
            step += 1
        assert open_step(release_step, period_s, delay_s) == step


def test_an_empty_reference_serves_no_candidate(job: SweepJob) -> None:
    delay_s = opening_delay_s(sample_scenario(job.population, 0, SEED))
    assert GripperParams().delay_min_s <= delay_s <= GripperParams().delay_max_s
    run = ReferenceRun(0.1, {0: (GateThresholds(), 0.1)}, delay_s, 0.002, 4000)
    assert run.serve(0) is None  # nothing recorded: not determined, so a full episode runs


PERIOD_S = 0.002
STEP0 = 100  # the simulator step of the first control cycle


def _feed(run: ReferenceRun, cycles: int, **change: object) -> list[bool]:
    """Feed ``run`` a made-up reference: present, then a grab at cycle 10 carrying half the
    weight (5 N); the person holds the object from cycle 60 on. ``change`` overrides a cycle's
    field: ``state_K``, ``holding_K``, ``done_K`` (K a cycle). Returns the stop answers."""
    stops = []
    for k in range(cycles):
        engaged = k >= 10
        state = change.get(f"state_{k}", "engaged" if engaged else "present")
        gate = {
            "grab_held": True,
            "load_share": 0.5,
            "lift_n": 5.0,
            "pull_n": 0.0,
            "lift_rise_n": 0.0,
        }
        holding = change.get(f"holding_{k}", k >= 60)
        record = SimpleNamespace(
            t_s=(STEP0 + k) * PERIOD_S,
            truth={"holding": holding, "take_start_s": 0.2 if k >= 10 else None},
            gate=gate if engaged else None,
        )
        done = bool(change.get(f"done_{k}", False))
        outputs = SimpleNamespace(
            state=state,
            events_sent=("grab",) if k == 10 else (),
            done=done,
            outcome="kept" if done else None,
            fault_reason=None,
        )
        stops.append(run(record, outputs))  # type: ignore[arg-type]
        if stops[-1]:
            break
    return stops


QUICK = GateThresholds(min_load_share=0.3, min_pull_n=3.0, dwell_s=0.01, min_lift_n=1.0)
NEVER = GateThresholds(min_load_share=0.9, min_pull_n=3.0, dwell_s=0.01, min_lift_n=1.0)
DELAY_S = 0.101  # command at step 115 (0.23 s): open at step 166 (0.332 s), cycle 66


def test_a_release_is_judged_on_the_cycle_before_the_fingers_open() -> None:
    run = ReferenceRun(0.2, {0: (QUICK, 0.2)}, DELAY_S, PERIOD_S, 1000)
    stops = _feed(run, 200)
    assert len(stops) == 66 and stops[-1]  # stopped once cycle 65 (o - 1) was seen
    served = run.serve(0)
    assert served is not None
    assert (served.outcome, served.t_release_cmd, served.t_released) == ("released", 0.23, 0.332)
    assert served.release_latency_s == 0.03 and served.t_take_start == 0.2
    run = ReferenceRun(0.2, {0: (QUICK, 0.2)}, DELAY_S, PERIOD_S, 1000)
    _feed(run, 200, holding_65=False)
    dropped = run.serve(0)
    assert dropped is not None and dropped.outcome == "dropped"


def test_what_a_reference_cannot_tell_is_left_to_a_full_episode() -> None:
    run = ReferenceRun(0.2, {0: (QUICK, 0.2)}, DELAY_S, PERIOD_S, 1000)
    _feed(run, 200, state_40="present")  # the loop would treat the arm differently
    assert run.serve(0) is None
    run = ReferenceRun(0.2, {0: (QUICK, 0.2)}, DELAY_S, PERIOD_S, 66)
    _feed(run, 66)  # the time limit ends the episode before cycle 66 records the opening
    assert run.serve(0) is None
    run = ReferenceRun(0.2, {0: (QUICK, 0.2)}, DELAY_S, PERIOD_S, 67)
    _feed(run, 67)
    assert run.serve(0) is not None


def test_a_candidate_that_never_releases_gets_the_references_outcome() -> None:
    run = ReferenceRun(0.2, {0: (QUICK, 0.2), 1: (NEVER, 0.2)}, DELAY_S, PERIOD_S, 1000)
    stops = _feed(run, 300, done_250=True)
    assert len(stops) == 251  # ran on for candidate 1 until the controller finished
    kept = run.serve(1)
    assert kept is not None and (kept.outcome, kept.t_release_cmd) == ("kept", None)
    served = run.serve(0)
    assert served is not None and served.outcome == "released"


def test_an_observer_only_reads_and_can_stop_the_episode(job: SweepJob) -> None:
    scenario = sample_scenario(job.population, 0, SEED)
    options = EpisodeOptions(controller=job.base_config, write=False, progress=False)
    seen: list[float] = []

    def watch(record: CycleRecord, outputs: ControllerOutputs) -> bool:
        seen.append(record.t_s)
        return False

    wall = {"cycle_time_us", "cycle_cpu_us", "rtf"}  # wall-clock measurements
    plain = run_episode(scenario, options)
    watched = run_episode(scenario, replace(options, observer=watch))
    assert {k: v for k, v in watched.items() if k not in wall} == {
        k: v for k, v in plain.items() if k not in wall
    }
    assert len(seen) > 1000 and seen == sorted(seen)
    stopped = run_episode(scenario, replace(options, observer=lambda r, o: r.t_s >= 1.0))
    assert stopped["duration_s"] == pytest.approx(1.0, abs=0.003)
