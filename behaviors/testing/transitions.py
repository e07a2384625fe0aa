"""Every transition of the handover chart, as data, and a way to drive each one.

:func:`chart_transitions` lists the chart's transitions (source, event, guard, target: the
rows of its markdown table, ``f"{HandoverChart:md}"``, which the project keeps as a golden
file); :func:`table_transitions` reads such a table back. :func:`drive_transition` takes a
fresh chart to a transition's source state (:func:`behaviors.testing.chart_in`), makes its
guard hold and the guards of the transitions tried before it on the same event fail
(:data:`GUARD_SETUPS`), sends the event with the arguments it needs (:data:`EVENT_ARGS`) and
returns the chart, for the test to check the target and what was done.

A new guard in the chart needs a :class:`GuardSetup` here, and a new state an event path in
:data:`behaviors.testing.EVENT_PATHS`: until then :func:`drive_transition` says which.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from behaviors.chart import HandoverChart
from behaviors.config import ControllerConfig
from behaviors.testing.chart_paths import EventStep, chart_in, gate_verdict
from behaviors.testing.config_source import ConfigSource, controller_config

#: The compound state whose transitions every operating state takes (stop, fault, error).
OPERATING = "operating"


@dataclass(frozen=True, slots=True)
class Transition:
    """One row of the chart's transition table, by ids: ``source`` a state id (or
    ``"operating"``), ``event`` an event id, ``guard`` the condition's name or None."""

    source: str
    event: str
    guard: str | None
    target: str

    def __str__(self) -> str:
        guard = f" [{self.guard}]" if self.guard else ""
        return f"{self.source} --{self.event}{guard}--> {self.target}"


def chart_transitions() -> list[Transition]:
    """The chart's transitions in the order of its markdown table (state by state)."""
    rows = []
    for state in HandoverChart.states_map.values():
        for transition in state.transitions:
            events = [str(e) for e in transition.events]
            if not events:  # the compound state's entry into its initial state
                continue
            guards = [str(c) for c in transition.cond]
            rows.append(
                Transition(
                    str(state.id),
                    events[0],
                    " and ".join(guards) or None,
                    str(transition.target.id),
                )
            )
    return rows


def table_transitions(table_md: str) -> list[Transition]:
    """The transitions of a markdown transition table (``f"{HandoverChart:md}"``: columns
    State, Event, Guard, Target by display name), by ids. A name the chart does not know
    raises ``KeyError`` naming it."""
    states = {s.name: str(s.id) for s in HandoverChart.states_map.values()}
    events: dict[str, str] = {}
    for event in HandoverChart.events:  # type: ignore[attr-defined]  # a class-level list
        events.setdefault(event.name, str(event.id))
    rows = []
    for line in table_md.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 4 or cells[0] in ("State", "") or set(cells[0]) <= {"-"}:
            continue
        source, event, guard, target = cells
        for name, known in ((source, states), (event, events), (target, states)):
            if name not in known:
                raise KeyError(f"{name!r} is no state or event of the chart")
        rows.append(Transition(states[source], events[event], guard or None, states[target]))
    return rows


@dataclass(frozen=True, slots=True)
class GuardSetup:
    """How to make a guard hold (or fail) on a chart in the transition's source state: the
    configuration to build the chart with, events to send first, and event arguments."""

    config: Callable[[ControllerConfig], ControllerConfig] = lambda c: c
    before: tuple[EventStep, ...] = ()
    kwargs: Mapping[str, Any] = field(default_factory=dict)


def _bumps(config: ControllerConfig, max_bumps: int) -> ControllerConfig:
    return dataclasses.replace(config, bump=dataclasses.replace(config.bump, max_bumps=max_bumps))


def _cues(config: ControllerConfig, max_cues: int) -> ControllerConfig:
    return dataclasses.replace(config, cue=dataclasses.replace(config.cue, max_cues=max_cues))


_TAP: EventStep = ("tap", {"cue_direction_xy": (1.0, 0.0)})

#: Per guard: (a setup under which it holds, a setup under which it fails).
GUARD_SETUPS: Mapping[str, tuple[GuardSetup, GuardSetup]] = {
    # The path's motion has had no bump yet: the first bump reaches a limit of one.
    "bump_limit_reached": (
        GuardSetup(config=lambda c: _bumps(c, 1)),
        GuardSetup(config=lambda c: _bumps(c, max(2, c.bump.max_bumps))),
    ),
    "cue_allowed": (
        GuardSetup(config=lambda c: _cues(c, max(1, c.cue.max_cues))),
        GuardSetup(config=lambda c: _cues(c, 1), before=(_TAP, ("arrived", {}))),
    ),
    "gate_allows": (
        GuardSetup(kwargs={"verdict": gate_verdict(True)}),
        GuardSetup(kwargs={"verdict": gate_verdict(False)}),
    ),
}

#: The arguments an event needs (a tap's direction, the gate's verdict, a reason).
EVENT_ARGS: Mapping[str, Mapping[str, Any]] = {
    "tap": {"cue_direction_xy": (1.0, 0.0)},
    "release": {"verdict": gate_verdict(True)},
    "fault_detected": {"reason": "fault injected by the test"},
    "stop_requested": {"reason": "stop requested by the test"},
}


def drive_transition(
    transition: Transition, from_state: str | None = None, config: ConfigSource = None
) -> HandoverChart:
    """A fresh chart taken through ``transition``: to its source (``from_state``, an
    operating state, for a transition of ``"operating"``), its guard made to hold and the
    guards tried before it on that event made to fail, the event sent at 100 s. The chart is
    returned with the commands of that event left on it (:meth:`HandoverChart.take_commands`).
    """
    source = from_state or transition.source
    if source == OPERATING:
        raise ValueError(f"{transition}: name the operating state to start from (from_state)")
    setups = []
    for other in chart_transitions():
        if (other.source, other.event) != (transition.source, transition.event):
            continue
        if other == transition:
            if other.guard is not None:
                setups.append(_setup(other.guard, holds=True))
            break
        if other.guard is not None:  # tried first: it must fail for this one to be taken
            setups.append(_setup(other.guard, holds=False))
    else:
        raise KeyError(f"{transition} is no transition of the chart")
    cfg = controller_config(config)
    for setup in setups:
        cfg = setup.config(cfg)
    chart = chart_in(source, cfg)
    kwargs = dict(EVENT_ARGS.get(transition.event, {}))
    t_s = 50.0
    for setup in setups:
        for event, event_kwargs in setup.before:
            chart.send_at(event, t_s, **event_kwargs)
            t_s += 1.0
        kwargs.update(setup.kwargs)
    chart.take_commands()
    chart.send_at(transition.event, 100.0, **kwargs)
    return chart


def _setup(guard: str, holds: bool) -> GuardSetup:
    if guard not in GUARD_SETUPS:
        raise KeyError(f"no GuardSetup for the guard {guard!r}: add one to GUARD_SETUPS")
    return GUARD_SETUPS[guard][0 if holds else 1]
