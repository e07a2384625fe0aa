"""A short fault soak: takers of the population, each with one random fault injected in a
chart state (every sensor fault kind, overruns, an exception in a stage; releasing and
verify included), each episode ended shortly after its fault. No drop, no open command while
a fault the safety rules must catch acts or after a fault or safe stop, every such fault
caught, and the logs read back complete (benchmarks/bench_fault_soak.py runs the long one)."""

from __future__ import annotations

import collections
from pathlib import Path

from behaviors.states import ChartState
from handover.record.reader import read_episode
from handover.tune.population import load_population
from handover.world.fault_injection import (
    InjectedFault,
    SoakVerdict,
    should_detect,
    soak_episode,
)

EPISODES = 100
SEED = 21
#: The main states, alike: the rarer ones (a lapsed grab, a slip) are the long soak's.
STATES = {
    state: 1.0
    for state in (
        ChartState.ACQUIRE,
        ChartState.TRANSPORT,
        ChartState.PRESENT,
        ChartState.ENGAGED,
        ChartState.RELEASING,
        ChartState.VERIFY,
        ChartState.RETREAT,
    )
}


def test_a_short_soak_of_faulty_episodes_never_drops_or_opens_unsafely(tmp_path: Path) -> None:
    population = load_population(None)
    runs: list[tuple[InjectedFault, SoakVerdict]] = []
    logs_read = 0
    for index in range(EPISODES):
        out = tmp_path / f"{index:03d}" if index % 10 == 0 else None
        fault, verdict, summary = soak_episode(
            population, index, SEED, out, stop_after_s=0.3, states=STATES
        )
        runs.append((fault, verdict))
        assert not verdict.dropped, (index, fault.label(), summary["outcome"])
        assert verdict.unsafe_opens == 0, (index, fault.label())
        assert not verdict.missed, (index, fault.label(), verdict.final_state)
        if out is not None:
            log = read_episode(out / "episode.mcap")
            assert log.end is None and log.summary["outcome"] == summary["outcome"]
            logs_read += 1
    injected = [(f, v) for f, v in runs if v.injected]
    kinds = collections.Counter(f.kind for f, _ in injected)
    states = collections.Counter(f.state for f, _ in injected)
    # The draw reaches every kind and the states around the release.
    assert set(kinds) == {
        "nan",
        "stale",
        "saturate",
        "spike",
        "bias_jump",
        "dropout",
        "overrun",
        "exception",
    }, kinds
    assert states[ChartState.RELEASING] >= 3 and states[ChartState.VERIFY] >= 3, states
    assert sum(v.detect is True for _, v in injected) >= 40
    assert sum(v.detect is False for _, v in injected) >= 5  # tolerated disturbances too
    assert logs_read == EPISODES // 10


def test_what_the_safety_rules_must_catch() -> None:
    def fault(kind: str, duration_s: float = 0.05, magnitude: float = 0.0) -> InjectedFault:
        return InjectedFault(kind, ChartState.ENGAGED, 0.1, duration_s, magnitude)  # type: ignore[arg-type]

    assert should_detect(fault("nan", 0.002)) is True
    assert should_detect(fault("exception")) is True
    assert should_detect(fault("stale", 0.5)) is True  # frozen past the rule's 10 cycles
    assert should_detect(fault("stale", 0.01)) is False  # a short freeze is tolerated
    assert should_detect(fault("spike", 0.01, 45.0)) is True  # past the force limit
    assert should_detect(fault("spike", 0.01, 5.0)) is False
    assert should_detect(fault("bias_jump", 5.0, -2.0)) is False
    assert should_detect(fault("bias_jump", 5.0, 10.0)) is False
    assert should_detect(fault("spike", 1.0, 10.0)) is None  # in between: counted apart
    assert should_detect(fault("overrun", 0.002)) is False  # one late cycle is ridden out
    assert should_detect(fault("overrun", 0.004)) is True  # two in a row: the safe stop
