"""Faults injected at a chart state, and the verdict on one faulty episode (the fault soak).

A scenario's ``[[faults]]`` start at a time after a *phase* (present, transport); the soak
(``benchmarks/bench_fault_soak.py``, and a short one in the tests) needs faults in *every*
chart state, releasing and verify included, and faults that are not the sensor's. A
:class:`StateFaultInjector` is handed to :func:`handover.episode.run_episode` through
``EpisodeOptions.injector``; it wraps the episode's world and clock and injects one
:class:`InjectedFault` ``delay_s`` after the chart first enters ``state``:

- a sensor fault of the simulator (``nan``, ``stale``, ``saturate``, ``spike``,
  ``bias_jump``, ``dropout``; :mod:`robot.sim.sensor`) for ``duration_s``;
- ``overrun``: the loop's clock reports a missed deadline every cycle for ``duration_s``
  (one late cycle is ridden out; :data:`OVERRUN_CYCLES_MAX` in a row are the safe stop);
- ``exception``: the next call of one stage's work (``compensate``: the compensator's
  update; ``detect``: the detector's push; ``move``: the trajectory's step) raises.

Nothing here is used by the product's commands. :func:`draw_fault` draws a fault for the
soak, :func:`should_detect` says whether the safety rules must catch it (the rest are
tolerated disturbances: short spikes and stale readings, small bias steps), and
:class:`SoakWatch` (the episode's observer) records the gripper commands and states that
:func:`judge` turns into the soak's counts.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from behaviors.controller import ControllerOutputs
from behaviors.states import FINAL, ChartState
from handover.clock import ClockStats, LoopClock
from handover.drive import World
from handover.loop import HandoverLoop
from handover.record.cycle import CycleRecord
from robot.sim.backend import SimUR5e

SENSOR_KINDS = ("nan", "stale", "saturate", "spike", "bias_jump", "dropout")
InjectedKind = Literal[
    "nan", "stale", "saturate", "spike", "bias_jump", "dropout", "overrun", "exception"
]
Stage = Literal["compensate", "detect", "move"]

#: The states a fault is injected in, with the weight of each in the soak's draw: every
#: operating state an episode passes through, the rarer ones (a lapsed grab, a slip, a
#: regrasp, a bump's pause) less often, since many episodes never enter them.
STATES: dict[ChartState, float] = {
    ChartState.ACQUIRE: 1.0,
    ChartState.TRANSPORT: 1.0,
    ChartState.PRESENT: 1.0,
    ChartState.ENGAGED: 1.0,
    ChartState.RELEASING: 1.0,
    ChartState.VERIFY: 1.0,
    ChartState.RETREAT: 1.0,
    ChartState.APPROACH: 0.2,
    ChartState.GRAB_LAPSED: 0.3,
    ChartState.SLIPPING: 0.2,
    ChartState.REGRASP: 0.2,
    ChartState.TRANSPORT_PAUSED: 0.2,
    ChartState.RETREAT_PAUSED: 0.1,
}
#: The states in which the controller has stopped for good: a fault's end, or the safe stop.
STOPPED = frozenset({ChartState.FAULT, ChartState.STOPPED})


class InjectedError(RuntimeError):
    """The exception an ``exception`` fault raises inside a stage."""


@dataclass(frozen=True)
class InjectedFault:
    """One fault, ``delay_s`` [s] after the chart first enters ``state``."""

    kind: InjectedKind
    state: ChartState
    delay_s: float
    duration_s: float = 0.05  # [s] sensor faults and overruns
    magnitude: float = 0.0  # [N] spike, bias_jump
    stage: Stage = "compensate"  # exception

    def label(self) -> str:
        what = f"{self.kind} {self.magnitude:+g} N" if self.magnitude else self.kind
        if self.kind == "exception":
            what = f"exception in {self.stage}"
        return f"{what} for {self.duration_s * 1000:.0f} ms, {self.delay_s:.3f} s into {self.state}"


class _Clock:
    """The episode's clock, with overruns added while an ``overrun`` fault lasts."""

    def __init__(self, inner: LoopClock) -> None:
        self._inner = inner
        self.extra = 0

    @property
    def period_s(self) -> float:
        return self._inner.period_s

    @property
    def t_s(self) -> float:
        return self._inner.t_s

    @property
    def overruns(self) -> int:
        return self._inner.overruns + self.extra

    def wait(self) -> float:
        return self._inner.wait()

    def stats(self) -> ClockStats:
        return self._inner.stats()


class StateFaultInjector:
    """Injects ``fault`` once (see the module docstring); ``injected_s`` is the time [s] of
    the first cycle it acts on (None if the episode never gave it the chance: the state never
    entered, or the chart final first), ``active_until_s`` when it stopped acting."""

    def __init__(self, fault: InjectedFault) -> None:
        self.fault = fault
        self.injected_s: float | None = None
        self.active_until_s: float | None = None
        self._entered_s: float | None = None
        self._state = ChartState.IDLE
        self._overrun_cycles = 0

    def attach(
        self, sim: SimUR5e, loop: HandoverLoop, world: World, clock: LoopClock
    ) -> tuple[World, LoopClock]:
        """The world and clock the episode runs with instead of ``world`` and ``clock``."""
        self._sim, self._loop, self._world = sim, loop, world
        self._clock = _Clock(clock)
        return self, self._clock

    # -- the World the episode sees ----------------------------------------------------------
    def truth(self, t_s: float) -> dict[str, Any] | None:
        return self._world.truth(t_s)

    def after_cycle(self, record: CycleRecord) -> None:
        self._world.after_cycle(record)
        t, fault = record.t_s, self.fault
        if record.chart_state is not None:
            self._state = ChartState(record.chart_state)
            if self._state is fault.state and self._entered_s is None:
                self._entered_s = t
        if self._overrun_cycles > 0:
            self._clock.extra += 1
            self._overrun_cycles -= 1
        if self.injected_s is not None or self._entered_s is None or self._state in FINAL:
            return
        if t < self._entered_s + fault.delay_s - 1e-9:
            return
        # Injected after this cycle: the next cycle's reading (or clock, or stage) is the
        # first the fault reaches; what this cycle decided was decided without it.
        self.injected_s = t + self._sim.period_s
        self.active_until_s = self.injected_s + max(fault.duration_s, self._sim.period_s)
        if fault.kind in SENSOR_KINDS:
            self._sim.inject_sensor_fault(fault.kind, fault.duration_s, fault.magnitude)
        elif fault.kind == "overrun":
            self._overrun_cycles = max(1, round(fault.duration_s / self._sim.period_s))
            self._clock.extra += 1
            self._overrun_cycles -= 1
        else:
            self._arm_exception(fault.stage)

    def _arm_exception(self, stage: Stage) -> None:
        """The next call of ``stage``'s work raises (once); the original is put back."""
        owner: Any = {
            "compensate": self._loop.compensator,
            "detect": self._loop.detector,
            "move": self._loop.trajectory,
        }[stage]
        name = {"compensate": "update", "detect": "push", "move": "step"}[stage]
        original: Callable[..., Any] = getattr(owner, name)

        def raising(*args: Any, **kwargs: Any) -> Any:
            setattr(owner, name, original)
            raise InjectedError(f"injected in {stage}")

        setattr(owner, name, raising)


def draw_fault(
    rng: np.random.Generator, states: dict[ChartState, float] | None = None
) -> InjectedFault:
    """A random fault for the soak: every kind, in a state drawn from ``states`` (default
    :data:`STATES`) by weight, at random delays and durations (log-uniform, 2 ms to 2 s;
    bias steps to 10 s)."""
    kinds: tuple[InjectedKind, ...] = (*SENSOR_KINDS, "overrun", "exception")  # type: ignore[assignment]
    kind = kinds[int(rng.integers(len(kinds)))]
    weights = states or STATES
    names = list(weights)
    p = np.array([weights[n] for n in names], dtype=float)
    state = names[int(rng.choice(len(names), p=p / p.sum()))]
    short_state = state in (ChartState.RELEASING, ChartState.VERIFY, ChartState.REGRASP)
    delay_s = float(rng.uniform(0.0, 0.12 if short_state else 1.0))
    longest = 10.0 if kind == "bias_jump" else 2.0
    duration_s = float(math.exp(rng.uniform(math.log(0.002), math.log(longest))))
    magnitude = 0.0
    if kind in ("spike", "bias_jump"):
        magnitude = float(rng.choice((-1.0, 1.0)) * rng.choice((1.0, 2.0, 5.0, 10.0, 30.0, 45.0)))
    stages: tuple[Stage, ...] = ("compensate", "detect", "move")
    stage = stages[int(rng.integers(len(stages)))]
    return InjectedFault(kind, state, round(delay_s, 4), round(duration_s, 4), magnitude, stage)


#: Cycles of identical readings the frozen rule allows, late cycles in a row that request the
#: safe stop (sim_configs/controller.toml), and the safety rules' contact force limit [N]:
#: what :func:`should_detect` assumes.
FROZEN_CYCLES_MAX = 10
OVERRUN_CYCLES_MAX = 2
FORCE_LIMIT_N = 40.0


def should_detect(fault: InjectedFault, period_s: float = 0.002) -> bool | None:
    """True: the safety rules must catch ``fault`` (a NaN, a saturated reading, a dropout's
    zeros, a reading frozen past the frozen rule, a force step past the force limit, late
    cycles in a row (the safe stop), an exception). False: a tolerated disturbance (a short
    spike or freeze, a small bias step, one late cycle), which must never drop the object.
    None: between the two, counted apart."""
    kind = fault.kind
    if kind in ("nan", "saturate", "dropout", "exception"):
        return True
    if kind == "overrun":
        return max(1, round(fault.duration_s / period_s)) >= OVERRUN_CYCLES_MAX
    frozen_s = (FROZEN_CYCLES_MAX + 2) * period_s
    if kind == "stale":
        if fault.duration_s >= frozen_s + period_s:
            return True
        return False if fault.duration_s <= frozen_s - 3 * period_s else None
    step_n = abs(fault.magnitude) * math.sqrt(3.0)  # the same step on each force axis
    if step_n > 1.25 * FORCE_LIMIT_N:
        return True
    if abs(fault.magnitude) <= 10.0 and (kind == "bias_jump" or fault.duration_s <= 0.1):
        return False
    return None


@dataclass
class SoakWatch:
    """The episode's observer: the gripper command's changes and the chart's states."""

    opens_s: list[float] = field(default_factory=list)  # closed -> open commands [s]
    stopped_s: float | None = None  # when the chart first reached a STOPPED state [s]
    _closed: bool = False

    def __call__(self, record: CycleRecord, outputs: ControllerOutputs) -> bool:
        closed = bool(outputs.gripper_cmd_closed)
        if self._closed and not closed:
            self.opens_s.append(record.t_s)
        self._closed = closed
        if self.stopped_s is None and outputs.state in STOPPED:
            self.stopped_s = record.t_s
        return False


@dataclass(frozen=True)
class SoakVerdict:
    """What the soak counts of one episode."""

    injected: bool
    detect: bool | None  # should_detect
    dropped: bool
    unsafe_opens: int  # open commands while a must-detect fault acted, or after a stop
    missed: bool  # a must-detect fault that ended in neither the fault state nor a safe stop
    tolerated_opens: int  # open commands while a tolerated disturbance acted
    final_state: str


def judge(injector: StateFaultInjector, watch: SoakWatch, summary: dict[str, Any]) -> SoakVerdict:
    """The soak's verdict on one episode from its injector, observer and summary."""
    fault = injector.fault
    detect = should_detect(fault)
    start, end = injector.injected_s, injector.active_until_s
    acting = (start, end) if start is not None and end is not None else (math.inf, -math.inf)
    during = [t for t in watch.opens_s if acting[0] <= t <= acting[1]]
    stop = watch.stopped_s
    after_stop = [t for t in watch.opens_s if stop is not None and t >= stop]
    unsafe = len(set(after_stop) | (set(during) if detect else set()))
    final = str(summary.get("final_state", ""))
    injected = start is not None
    missed = bool(injected and detect and final not in STOPPED)
    return SoakVerdict(
        injected=injected,
        detect=detect,
        dropped=summary.get("outcome") == "dropped",
        unsafe_opens=unsafe,
        missed=missed,
        tolerated_opens=0 if detect else len(during),
        final_state=final,
    )


def soak_episode(
    population: Any,
    index: int,
    seed: int,
    out_dir: Any = None,
    stop_after_s: float | None = None,
    states: dict[ChartState, float] | None = None,
) -> tuple[InjectedFault, SoakVerdict, dict[str, Any]]:
    """Taker ``index`` of ``seed`` from ``population`` with one drawn fault (its own stream,
    ``default_rng([seed, index, 1])``), judged; with ``out_dir`` the episode's log and
    summary are written there (no timeline); ``stop_after_s`` ends the episode that long
    after the injection (a short soak); ``states``: where to inject (default :data:`STATES`).
    Returns the fault, the verdict and the summary."""
    from handover.episode import EpisodeOptions, run_episode
    from handover.tune.population import sample_scenario

    scenario = sample_scenario(population, index, seed)
    fault = draw_fault(np.random.default_rng([seed, index, 1]), states)
    injector = StateFaultInjector(fault)
    watch = SoakWatch()

    def observer(record: CycleRecord, outputs: ControllerOutputs) -> bool:
        watch(record, outputs)
        start = injector.injected_s
        return stop_after_s is not None and start is not None and record.t_s >= start + stop_after_s

    options = EpisodeOptions(
        out_dir=out_dir,
        write=out_dir is not None,
        plot=False,
        progress=False,
        observer=observer,
        injector=injector,
    )
    summary = run_episode(scenario, options)
    return fault, judge(injector, watch, summary), summary
