"""Driving the handover chart alone, by events: a chart in any state, one event at a time.

:data:`EVENT_PATHS` holds, for every operating state, the events (with their arguments) that
lead from ``idle`` to it; :func:`chart_in` builds a fresh
:class:`behaviors.chart.HandoverChart` and sends them (one event per second of loop time),
then clears the commands they left, so a test sees only what its own events do.
:func:`send` sends one event and returns the motion commands and load change it left.
:func:`gate_verdict` builds the release gate's verdict that ``release`` carries.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from behaviors.chart import HandoverChart
from behaviors.commands import LoadChange, MotionCommand, PositionBase
from behaviors.release_gate import GateVerdict
from behaviors.states import ChartState
from behaviors.testing.config_source import ConfigSource, controller_config

#: Where the kit's chart and controller pick the object up and retreat to, and where they
#: present it (flange positions, base frame [m]).
HOME_M: PositionBase = (0.30, 0.10, 0.30)
HANDOVER_M: PositionBase = (0.60, 0.00, 0.30)

#: One chart event and its keyword arguments (they reach the guards and actions).
EventStep = tuple[str, Mapping[str, Any]]

#: The commands one event leaves: motion commands in order, and a payload change or None.
Commands = tuple[tuple[MotionCommand, ...], LoadChange | None]


def gate_verdict(release: bool = True) -> GateVerdict:
    """A release gate verdict with a grab held and half the load carried (2 N of lift) for
    0.1 s: ``release`` True opens the gate (the condition and the share reached), False keeps
    it closed (neither reached)."""
    return GateVerdict(
        release=release,
        condition=release,
        grab_held=True,
        load_share=0.5,
        lift_n=2.0,
        load_share_reached=release,
        pull_n=0.0,
        pull_reached=False,
        held_s=0.1,
        lift_rise_n=0.0,
    )


_START: list[EventStep] = [("start", {})]
_TRANSPORT = [*_START, ("object_held", {})]
_PRESENT = [*_TRANSPORT, ("arrived", {})]
_ENGAGED = [*_PRESENT, ("grab", {})]
_GRAB_LAPSED = [*_ENGAGED, ("grab_ended", {})]
_RELEASING = [*_ENGAGED, ("release", {"verdict": gate_verdict(True)})]
_VERIFY = [*_RELEASING, ("gripper_opened", {})]
_RETREAT = [*_VERIFY, ("load_left", {})]

#: The events that lead from ``idle`` to each operating state (the retreat's follows a
#: verified handover: its gripper is empty, its outcome ``released``).
EVENT_PATHS: Mapping[ChartState, tuple[EventStep, ...]] = {
    ChartState.IDLE: (),
    ChartState.ACQUIRE: tuple(_START),
    ChartState.TRANSPORT: tuple(_TRANSPORT),
    ChartState.TRANSPORT_PAUSED: (*_TRANSPORT, ("bump", {})),
    ChartState.PRESENT: tuple(_PRESENT),
    ChartState.APPROACH: (*_PRESENT, ("tap", {"cue_direction_xy": (1.0, 0.0)})),
    ChartState.ENGAGED: tuple(_ENGAGED),
    ChartState.GRAB_LAPSED: tuple(_GRAB_LAPSED),
    ChartState.SLIPPING: (*_GRAB_LAPSED, ("slip", {})),
    ChartState.RELEASING: tuple(_RELEASING),
    ChartState.VERIFY: tuple(_VERIFY),
    ChartState.REGRASP: (*_VERIFY, ("load_remains", {})),
    ChartState.RETREAT: tuple(_RETREAT),
    ChartState.RETREAT_PAUSED: (*_RETREAT, ("bump", {})),
}


def new_chart(
    config: ConfigSource = None,
    home_position_m: Any = HOME_M,
    handover_position_m: Any = HANDOVER_M,
) -> HandoverChart:
    """A fresh chart in ``idle`` (``config``: a ControllerConfig, a controller.toml path, or
    None for the defaults)."""
    return HandoverChart(controller_config(config), home_position_m, handover_position_m)


def chart_in(state: str, config: ConfigSource = None) -> HandoverChart:
    """A fresh chart driven to ``state`` (an operating state's name) along
    :data:`EVENT_PATHS`, one event per second of loop time from 0 s, commands cleared.
    Raises ``KeyError`` for a state without a path, ``AssertionError`` if the path does not
    lead there (the chart or ``config`` changed the way to it)."""
    path = EVENT_PATHS[ChartState(state)]
    chart = new_chart(config)
    for i, (event, kwargs) in enumerate(path):
        chart.send_at(event, float(i), **kwargs)
    if chart.state_id != state:
        events = " -> ".join(event for event, _ in path)
        raise AssertionError(f"the path to {state!r} ({events}) ends in {chart.state_id!r}")
    chart.take_commands()
    return chart


def send(chart: HandoverChart, event: str, t_s: float = 100.0, **kwargs: Any) -> Commands:
    """Send ``event`` at loop time ``t_s`` [s] (by default 100 s, after any path of
    :func:`chart_in`); return the motion commands and load change it left (and clear them)."""
    chart.send_at(event, t_s, **kwargs)
    return chart.take_commands()
