"""Shared reference episodes: one simulation serves every candidate, with the same results.

Before the release command, a candidate's episode differs from another's only through the
release gate's verdict (the chart's ``gate_allows`` guard in ``engaged``) and the grace time
(``grab_lapsed -> present`` after ``grace_s``); the simulated person follows their scripted
timeline and does not react to the robot until the object is taken. So per person and grace
value the tuner runs ONE reference episode whose gate can never release
(:func:`reference_config`), records each cycle's chart state, the chart events, the gate's
inputs (grab held, load share, lift, pull, the lift's rise) and the person's ground truth,
and replays every candidate's gate over those cycles exactly as the controller evaluates it
(:class:`GateReplay`: the condition for its thresholds, the dwell with its resets on
entering ``engaged``: :func:`behaviors.release_gate.gate_step`, as the controller steps it;
:func:`~behaviors.release_gate.gate_step_releases`, its verdict's ``release`` alone).

A candidate's first release cycle ``r`` decides the rest:

- the gripper's opening delay is the simulator's second draw of its gripper generator (the
  first closed it at acquire; :func:`opening_delay_s`), so the cycle ``o`` at which the fingers
  are fully open, and with it the verdict, follow: ``released`` if the person held the object
  on the cycle before (the simulator decides on that cycle's ``set_person_holding``),
  ``dropped`` if not. This holds while the reference's chart stays in ``engaged``,
  ``grab_lapsed`` or ``slipping`` from ``r`` to ``o - 1``: then the loop treats the arm
  exactly as in the candidate's ``releasing`` (no motion, no re-zero, the same compensation)
  and the readings, and the safety rules' verdicts on them, are the same;
- a candidate that never releases runs the reference episode itself (its gate's verdicts
  are all "no", like the reference's): its outcome is the reference's.

A candidate with another grace value follows the reference until a grab lapse that its own
grace would end differently (:class:`GraceWatch` finds that cycle). If it releases before
that cycle it is served here; otherwise it needs the reference of its own grace value: with
two grace values forked from this one inside the lapse (:class:`ReferenceFork`), else run
from the start. Any case not covered (the reference's chart leaving those states
while the gripper opens, a reference stopped before a candidate's opening, an opening after
the episode's time limit) runs the candidate's full episode instead.
The one premise: after the fingers opened, nothing changes the verdict (the object has left;
the fault rules, which "win" in the verdict, are not tripped by the arm retreating without
it). tests/handover/test_tune_shared.py checks the whole against full episodes.
"""

from __future__ import annotations

import contextlib
import math
import os
import pickle
import signal
from dataclasses import asdict, dataclass, replace
from typing import Any, NoReturn

from behaviors.chart import Deadline
from behaviors.config import ControllerConfig, GateThresholds
from behaviors.controller import ControllerOutputs
from behaviors.gate_trackers import DwellTracker
from behaviors.release_gate import DWELL_SLACK_S, gate_step_releases, pushed
from behaviors.states import HANDLING, ChartState
from handover.record.cycle import CycleRecord
from handover.tune.sweep import EpisodeResult, SweepJob, run_task
from handover.world.scenario import Scenario

#: A force no reading reaches (the safety rules fault above 40 N first) [N].
NEVER_N = 1e9
#: The controller's clock slack for deadlines [s] (behaviors.controller._EPS_S).
DEADLINE_SLACK_S = 1e-9
#: Chart events that leave ``grab_lapsed`` before its deadline is checked.
_LAPSE_EXITS = frozenset({"grab", "slip", "touch", "fault_detected", "stop_requested"})


def reference_config(
    base: ControllerConfig, grace_s: float, fast_window_s: float | None = None
) -> ControllerConfig:
    """``base`` with ``grace_s`` and a gate that can never release: it needs a lift or a pull
    of :data:`NEVER_N`, far above the force limit at which the safety rules fault first.
    ``fast_window_s`` (default: the base's): the window over which it records the lift's
    rise; the shortest of the candidates', from which :class:`RiseReplay` finds the others."""
    # Every other gate field (dwell, the onset-lift cap) stays the base's: the reference's
    # recorded gate inputs are then the ones each candidate's own episode would see. The
    # window only sets the recorded rise (the fast take is shut by fast_lift_n).
    gate = replace(
        base.gate,
        min_load_share=1.0,
        min_pull_n=NEVER_N,
        min_lift_n=NEVER_N,
        fast_lift_n=NEVER_N,
        fast_window_s=base.gate.fast_window_s if fast_window_s is None else fast_window_s,
    )
    return replace(base, gate=gate, gestures=replace(base.gestures, grace_s=grace_s))


def reference_window_s(gates: list[GateThresholds]) -> float | None:
    """The shortest positive fast-take window among ``gates`` (None: no fast take at all)."""
    windows = [g.fast_window_s for g in gates if g.fast_window_s > 0.0]
    return min(windows) if windows else None


class RiseReplay:
    """The lift's rise over ``window_s`` from a reference that recorded it over a shorter or
    equal ``reference_s``, the same numbers :class:`behaviors.gate_trackers.LiftRise` gives.

    The controller restarts the rise on entering ``engaged`` and on every cycle before the
    grab's onset has settled, so in each stay the recorded rise is NaN until
    ``reference_s`` after the first settled cycle. The first recorded number shows which
    cycle that was (the newest reading at least ``reference_s`` older, as the tracker's),
    and is checked to the bit: ``lift - that lift``. From there on the rise over
    ``window_s >= reference_s`` is the newest lift minus the newest settled reading at least
    ``window_s`` older, NaN while there is none. :attr:`broken` is set if the check fails
    (the candidate then runs its own episode).
    """

    __slots__ = ("window_s", "reference_s", "_t", "_lift", "_start", "_front", "broken")

    def __init__(self, window_s: float, reference_s: float) -> None:
        self.window_s = window_s
        self.reference_s = reference_s
        self._t: list[float] = []
        self._lift: list[float] = []
        self._start: int | None = None  # index of the stay's first settled reading
        self._front = 0
        self.broken = False

    def reset(self) -> None:
        """A new stay in ``engaged``."""
        self._t.clear()
        self._lift.clear()
        self._start = None
        self._front = 0

    def feed(self, t_s: float, lift_n: float, recorded_rise_n: float) -> float:
        """This gate cycle's lift [N] and the rise the reference recorded [N]; returns the
        rise over :attr:`window_s` [N] (NaN before the tracker would have one)."""
        times, lifts = self._t, self._lift
        times.append(t_s)
        lifts.append(lift_n)
        start = self._start
        if start is None:
            if recorded_rise_n != recorded_rise_n:  # NaN: not settled, or not long enough
                return math.nan
            limit = self.reference_s - DWELL_SLACK_S
            start = len(times) - 1
            while start > 0 and not t_s - times[start] >= limit:
                start -= 1
            if lift_n - lifts[start] != recorded_rise_n and recorded_rise_n == recorded_rise_n:
                self.broken = True
            self._start = self._front = start
        limit = self.window_s - DWELL_SLACK_S
        front = self._front
        last = len(times) - 1
        while front < last and t_s - times[front + 1] >= limit:
            front += 1
        self._front = front
        if t_s - times[front] >= limit:
            return lift_n - lifts[front]
        return math.nan


def opening_delay_s(scenario: Scenario) -> float:
    """How long [s] the simulated gripper takes to open on the first release command.

    The simulator's gripper draws one delay per command from its own generator (spawned as in
    :func:`handover.world.sim_world.episode_rngs` and ``SimUR5e``); before the first release it has
    drawn once, to close at acquire. The delay is that generator's second draw.
    """
    from handover.world.sim_params import load_sim_params
    from handover.world.sim_world import episode_rngs

    params = load_sim_params(overrides=scenario.sensor).gripper
    sim_rng, _ = episode_rngs(scenario)
    _, gripper_rng = sim_rng.spawn(2)
    gripper_rng.uniform(params.delay_min_s, params.delay_max_s)  # closing at acquire
    return float(gripper_rng.uniform(params.delay_min_s, params.delay_max_s))


def open_step(release_step: int, period_s: float, delay_s: float) -> int:
    """The simulator step at which the fingers are fully open after a command at step
    ``release_step`` (the first step whose time ``step * period_s`` reaches the deadline)."""
    end_s = release_step * period_s + delay_s
    step = release_step + 1
    while step * period_s < end_s:
        step += 1
    return step


class GateReplay:
    """One candidate's release gate over the reference's cycles: its first release cycle.

    With ``margin`` it also measures how close the gate came to opening before the take
    (:attr:`peak_before_take`: the highest closeness held for the dwell, 1 or more where it
    opened; :func:`closeness`) and what the person held by the gate's own reading when it
    opened (:attr:`held_at_release`): the falsifier's guide (handover.tune.falsify).
    """

    __slots__ = (
        "thresholds",
        "_dwell",
        "release_k",
        "_margin",
        "_recent",
        "peak_before_take",
        "held_at_release",
    )

    def __init__(self, thresholds: GateThresholds, margin: bool = False) -> None:
        self.thresholds = thresholds
        self._dwell = DwellTracker()
        self.release_k: int | None = None
        self._margin = margin
        self._recent: list[tuple[float, float]] = []  # (t, closeness) within the dwell
        self.peak_before_take = -math.inf
        self.held_at_release: float | None = None

    def feed(
        self,
        k: int,
        t_s: float,
        entered_engaged: bool,
        gate: tuple[bool, float, float, float, float] | None,
        before_take: bool = True,
    ) -> bool:
        """Cycle ``k`` (``gate``: the gate's inputs grab held, load share, lift [N], pull [N],
        the lift's rise [N] over this candidate's window, if the controller evaluated it;
        ``before_take``: the person's take has not begun in this grab); returns True on the
        cycle this candidate releases."""
        if self.release_k is not None:
            return False
        if entered_engaged:  # (re-)entered this cycle, before the gate ran: the dwell resets
            self._dwell.reset()
            self._recent.clear()
        if gate is None:
            return False
        grab, share, lift, pull, rise = gate
        released = gate_step_releases(
            self._dwell, t_s, grab, share, lift, pull, rise, self.thresholds
        )
        if self._margin:
            self._track(t_s, gate, before_take)
        if released:
            self.release_k = k
            if self._margin:
                held = max(share, pull / self.thresholds.min_pull_n)
                self.held_at_release = min(max(held, 0.0), 1.0) if held == held else 0.0
            return True
        return False

    def _track(
        self, t_s: float, gate: tuple[bool, float, float, float, float], before_take: bool
    ) -> None:
        recent = self._recent
        recent.append((t_s, closeness(gate, self.thresholds)))
        horizon = t_s - self.thresholds.dwell_s - DWELL_SLACK_S
        while recent[0][0] < horizon:
            recent.pop(0)
        if before_take:
            held = min(c for _, c in recent)
            if held > self.peak_before_take:
                self.peak_before_take = held


def _ratio(value: float, threshold: float) -> float:
    """``value / threshold``, 1 or more where the value reaches the threshold (NaN: 0)."""
    if value != value:
        return 0.0
    if threshold <= 0.0:
        return 2.0 if value >= threshold else 0.0
    return value / threshold


def closeness(gate: tuple[bool, float, float, float, float], thresholds: GateThresholds) -> float:
    """How close one cycle's gate inputs are to the gate's condition: 1 or more where it
    holds, the ratio of each input to its threshold otherwise (an AND is the smallest ratio,
    an OR the largest; no grab, or a push towards the robot on the load path: 0)."""
    grab, share, lift, pull, rise = gate
    if not grab:
        return 0.0
    load = 0.0
    if not pushed(lift, pull, thresholds):
        by_lift = _ratio(lift, thresholds.min_lift_n)
        if thresholds.fast_window_s > 0.0 and rise == rise:
            fast = min(_ratio(lift, thresholds.fast_lift_n), _ratio(rise, thresholds.fast_rise_n))
            by_lift = max(by_lift, fast)
        load = min(_ratio(share, thresholds.min_load_share), by_lift)
    return max(load, _ratio(pull, thresholds.min_pull_n))


class GraceWatch:
    """Where a chart with grace ``grace_s`` first leaves a reference with ``reference_s``.

    In ``grab_lapsed`` the chart leaves on a grab, slip or touch event or a fault (handled
    before the deadline) or, failing those, on the first cycle whose time reaches the entry
    time plus the grace (the controller's ``t >= deadline - 1 ns``). The paths are the same
    while both graces end every lapse on the same cycle in the same way.
    """

    __slots__ = ("grace_s", "diverged_k", "_entry_t", "_entry_k", "_same")

    def __init__(self, grace_s: float, reference_s: float) -> None:
        self.grace_s = grace_s
        self._same = grace_s == reference_s
        self.diverged_k: int | None = None
        self._entry_t: float | None = None
        self._entry_k = -1

    def feed(self, k: int, t_s: float, sent: tuple[str, ...]) -> None:
        """Cycle ``k`` at ``t_s`` [s] with the chart events the reference sent, in order;
        sets :attr:`diverged_k` on the first cycle the two charts differ."""
        if self._same or self.diverged_k is not None:
            return
        for event in sent:
            if self._entry_t is None:
                if event == "grab_ended":  # engaged -> grab_lapsed (the reference never releases)
                    self._entry_t, self._entry_k = t_s, k
            elif event in _LAPSE_EXITS:
                self._entry_t = None  # left before any deadline check of this cycle
        if self._entry_t is None or k == self._entry_k:
            return
        fires = t_s >= (self._entry_t + self.grace_s) - DEADLINE_SLACK_S
        reference_fires = "grace_elapsed" in sent
        if fires != reference_fires:
            self.diverged_k = k
        elif fires:
            self._entry_t = None

    @property
    def in_lapse(self) -> bool:
        """The reference is in a grab lapse both charts are still in."""
        return self._entry_t is not None

    @property
    def entered_k(self) -> int:
        """The cycle of the last lapse's entry (-1: none yet)."""
        return self._entry_k

    def enter(self, k: int, t_s: float) -> None:
        """Start watching from inside a lapse entered on cycle ``k`` at ``t_s`` [s]."""
        self._entry_t, self._entry_k = t_s, k


@dataclass(frozen=True)
class Served:
    """A candidate's result from a reference: what its summary would say."""

    outcome: str
    t_take_start: float | None
    t_release_cmd: float | None
    t_released: float | None
    release_latency_s: float | None
    fault_reason: str | None


class ReferenceRun:
    """The observer of one reference episode: records the cycles, replays every candidate's
    gate as they come, and stops the episode once nothing more can be learnt from it.

    ``reference_window_s``: the window of the rise the reference records (its
    configuration's ``fast_window_s``); a candidate with a longer one gets its rise from a
    :class:`RiseReplay`. ``margin``: measure each candidate's closeness to opening too.
    """

    def __init__(
        self,
        reference_grace_s: float,
        candidates: dict[int, tuple[GateThresholds, float]],
        delay_s: float,
        period_s: float,
        n_cycles: int,
        reference_window_s: float | None = None,
        margin: bool = False,
        fork_grace_s: float | None = None,
    ) -> None:
        self.grace_s = reference_grace_s
        self.n_cycles = n_cycles  # the episode's control cycles at most (its time limit)
        self.delay_s = delay_s
        self.period_s = period_s
        # Candidates that differ only in grace share one replay: same gate, same verdicts.
        unique: dict[GateThresholds, GateReplay] = {}
        for gate, _ in candidates.values():
            if gate not in unique:
                unique[gate] = GateReplay(gate, margin)
        self.replays = {c: unique[gate] for c, (gate, _) in candidates.items()}
        self.grace_of = {c: grace for c, (_, grace) in candidates.items()}
        self.watches = {g: GraceWatch(g, reference_grace_s) for g in set(self.grace_of.values())}
        # The rise over each window the reference does not record itself.
        self.rises: dict[float, RiseReplay] = {}
        if reference_window_s is not None:
            for gate in unique:
                w = gate.fast_window_s
                if w > 0.0 and w != reference_window_s and w not in self.rises:
                    self.rises[w] = RiseReplay(w, reference_window_s)
        self._reference_window_s = reference_window_s
        self._live = list(unique.values())  # not released yet
        self._watching = [w for g, w in self.watches.items() if g != reference_grace_s]
        self.t_s: list[float] = []
        self.state: list[ChartState] = []
        self.holding: list[bool] = []
        self.take_start_s: list[float | None] = []
        self.step0: int | None = None  # simulator step of cycle 0
        self.stopped_early = False
        self.final: ControllerOutputs | None = None
        self._horizon_k = -1  # the last cycle a released candidate's opening needs
        self.fork = ReferenceFork(self, fork_grace_s) if fork_grace_s is not None else None

    def bind(self, loop: Any) -> None:
        """The episode's loop (``EpisodeOptions.on_loop``): the fork reaches its controller."""
        if self.fork is not None:
            self.fork.loop = loop

    def __call__(self, record: CycleRecord, outputs: ControllerOutputs) -> bool:
        k = len(self.t_s)
        t = record.t_s
        if self.step0 is None:
            self.step0 = int(round(t / self.period_s))
        state = outputs.state
        if state is ChartState.RELEASING:  # reference_config makes this impossible
            raise RuntimeError("the reference episode released: its gate must never open")
        truth = record.truth or _NO_TRUTH
        take_start = truth.get("take_start_s")
        self.t_s.append(t)
        self.state.append(state)
        self.holding.append(bool(truth.get("holding", False)))
        self.take_start_s.append(take_start)
        sent = outputs.events_sent
        for watch in self._watching:
            watch.feed(k, t, sent)
        g = record.gate
        if sent or g is not None:
            entered = "grab" in sent  # only a transition into engaged accepts it
            if entered:
                for rise in self.rises.values():
                    rise.reset()
            inputs = None
            rises: dict[float, float] = {}
            if g is not None:
                lift = float(g["lift_n"])
                recorded = float(g["lift_rise_n"])
                inputs = (
                    bool(g["grab_held"]),
                    float(g["load_share"]),
                    lift,
                    float(g["pull_n"]),
                    recorded,
                )
                for window, rise in self.rises.items():
                    rises[window] = rise.feed(t, lift, recorded)
            before_take = take_start is None or t < take_start
            released = False
            for replay in self._live:
                given = inputs
                if given is not None and rises:
                    w = replay.thresholds.fast_window_s
                    if w in rises:
                        given = (*given[:4], rises[w])
                if replay.feed(k, t, entered, given, before_take):
                    released = True
                    self._horizon_k = max(self._horizon_k, self.open_k(k) - 1)
            if released:
                self._live = [r for r in self._live if r.release_k is None]
        self.final = outputs
        fork = self.fork
        if fork is not None and fork.after_cycle(k, t, sent, state):
            return True  # a fork whose lapse ended as the parent's: nothing to learn
        if outputs.done:
            return True  # the tail after the final state changes nothing the tuner keeps
        if k >= self._horizon_k and all(
            self._diverged(c) for c, r in self.replays.items() if r.release_k is None
        ):
            self.stopped_early = True
            return True
        return False

    def open_k(self, release_k: int) -> int:
        """The cycle on which the fingers are fully open after a release at ``release_k``."""
        assert self.step0 is not None
        step = self.step0 + release_k
        return release_k + open_step(step, self.period_s, self.delay_s) - step

    def _diverged(self, candidate: int) -> bool:
        return self.watches[self.grace_of[candidate]].diverged_k is not None

    def serve(self, candidate: int) -> Served | None:
        """The candidate's result, or None when this reference does not determine it."""
        replay = self.replays[candidate]
        w = replay.thresholds.fast_window_s
        if w in self.rises and self.rises[w].broken:
            return None  # its rise could not be found from the recorded one: its own episode
        release_k = replay.release_k
        diverged_k = self.watches[self.grace_of[candidate]].diverged_k
        if release_k is not None and (diverged_k is None or release_k < diverged_k):
            o = self.open_k(release_k)
            if o >= self.n_cycles or o - 1 >= len(self.t_s):
                return None  # the episode ends before cycle o records the opening, or unseen
            if any(s not in HANDLING for s in self.state[release_k:o]):
                return None
            assert self.step0 is not None
            t_cmd = self.t_s[release_k]
            take = self.take_start_s[release_k]
            t_open = (self.step0 + o) * self.period_s
            return Served(
                outcome="released" if self.holding[o - 1] else "dropped",
                t_take_start=_r(take),
                t_release_cmd=_r(t_cmd),
                t_released=_r(t_open),
                release_latency_s=None if take is None else round(t_cmd - take, 4),
                fault_reason=None,
            )
        if diverged_k is not None or self.stopped_early or self.final is None:
            return None
        faulted = self.final.outcome == "fault"
        return Served(
            outcome="fault" if faulted else "kept",
            t_take_start=None,
            t_release_cmd=None,
            t_released=None,
            release_latency_s=None,
            fault_reason=self.final.fault_reason,
        )


#: Fork a reference episode at a grab lapse for the other grace value instead of running
#: that grace's reference from the start (:class:`ReferenceFork`). The Ray backend turns it
#: off in its workers (a process with Ray's threads is not forked).
FORK_REFERENCES = hasattr(os, "fork")
#: How many cycles before the earlier grace deadline of a lapse the parent forks (the two
#: episodes are the same until that deadline's cycle; a lapse that ends sooner needs no fork).
FORK_LEAD_CYCLES = 3


@dataclass(frozen=True)
class ForkResult:
    """What a forked reference hands its parent: every candidate's result from it (None:
    not determined there) and the gate replays behind them."""

    served: dict[int, Served | None]
    replays: dict[int, GateReplay]


class ReferenceFork:
    """The reference of a second grace value, forked from the running reference (``os.fork``).

    The two references are the same episode until a grab lapse that the two grace values end
    differently (:class:`GraceWatch`), and the grace acts only through the deadline the chart
    arms on entering ``grab_lapsed`` (``now + grace_s``). So a few cycles before a lapse
    reaches the earlier of the two deadlines the parent forks: the child re-arms the lapse's
    deadline and sets its configuration's grace to ``other_grace_s``, which makes it, from
    that cycle on, the episode the other grace's reference would be, and replays the
    candidates on as that reference. If the lapse still ends the same way for both (a new
    grab), the child stops at once; otherwise it runs to its own end and
    hands its results to the parent through a pipe (:meth:`finish_child`). The parent waits
    for its children only after its own episode (:meth:`collect`): it keeps the result of the
    one that ran on, and its own episode is the same with or without the forks.
    """

    def __init__(self, run: ReferenceRun, other_grace_s: float) -> None:
        self.run = run
        self.other_grace_s = other_grace_s
        self.loop: Any = None  # the episode's HandoverLoop (ReferenceRun.bind)
        self.children: list[tuple[int, int]] = []  # (pid, the pipe's read end)
        self.is_child = False
        self.useless = False  # a child whose lapse ended as the parent's
        self.result: ForkResult | None = None  # the parent's, from the child that ran on
        self._write_fd = -1
        self._parent_watch: GraceWatch | None = None  # a child's watch on the parent's grace
        self._lapse: tuple[int, float, float] | None = None  # (entry cycle, its t, chart now)

    def after_cycle(self, k: int, t_s: float, sent: tuple[str, ...], state: ChartState) -> bool:
        """After cycle ``k``'s replays: in the parent, note a lapse's first cycle and fork a
        few cycles before the earlier of the two deadlines (a lapse that ends sooner needs no
        fork); True when the episode can stop (a child whose lapse ended as the parent's)."""
        if self.is_child:
            watch = self._parent_watch
            if watch is not None and watch.diverged_k is None and not watch.in_lapse:
                self.useless = True
                return True
            return False
        watch = self.run.watches.get(self.other_grace_s)
        if self.loop is None or watch is None or watch.diverged_k is not None:
            return False
        if not watch.in_lapse:
            self._lapse = None
            return False
        chart = self.loop.controller.chart
        if watch.entered_k == k:  # the lapse's first cycle: the chart armed its deadline now
            deadline = getattr(chart, "deadline", None)
            now_s = getattr(chart, "now_s", None)
            armed = (
                "grab_ended" in sent
                and state is ChartState.GRAB_LAPSED
                and isinstance(deadline, Deadline)
                and isinstance(now_s, float)
                and deadline.state is ChartState.GRAB_LAPSED
                and deadline.event == "grace_elapsed"
                and deadline.t_s == now_s + self.run.grace_s
            )
            # Else not the lapse the watch saw begin (or a chart that arms it otherwise): no
            # fork, the sequential way.
            self._lapse = (k, t_s, now_s) if armed and now_s is not None else None
        lapse = self._lapse
        if lapse is None or lapse[0] != watch.entered_k:
            return False
        entry_k, entry_t, entry_now = lapse
        first_deadline_s = entry_now + min(self.run.grace_s, self.other_grace_s)
        if t_s + FORK_LEAD_CYCLES * self.run.period_s >= first_deadline_s:
            self._lapse = None  # one fork per lapse
            deadline = chart.deadline
            if deadline is not None and deadline.t_s == entry_now + self.run.grace_s:
                self._fork(entry_k, entry_t, entry_now, chart)
        return False

    def _fork(self, entry_k: int, entry_t_s: float, entry_now_s: float, chart: Any) -> None:
        """Fork inside the lapse entered on cycle ``entry_k`` (record time ``entry_t_s``, the
        chart's clock ``entry_now_s`` then): the child becomes the other grace's reference."""
        try:
            read_fd, write_fd = os.pipe()
        except OSError:
            return
        try:
            pid = os.fork()
        except OSError:
            os.close(read_fd)
            os.close(write_fd)
            return
        if pid:
            os.close(write_fd)
            self.children.append((pid, read_fd))
            return
        os.close(read_fd)
        for _, fd in self.children:  # the earlier children are the parent's
            os.close(fd)
        self.children = []
        self.is_child = True
        self._write_fd = write_fd
        run, grace = self.run, self.other_grace_s
        parent_grace = run.grace_s
        run.grace_s = grace
        parent_watch = GraceWatch(parent_grace, grace)
        parent_watch.enter(entry_k, entry_t_s)
        run.watches = {grace: GraceWatch(grace, grace), parent_grace: parent_watch}
        run._watching = [parent_watch]
        self._parent_watch = parent_watch
        config = chart.config
        config = replace(config, gestures=replace(config.gestures, grace_s=grace))
        chart.config = config
        self.loop.controller.config = config
        chart.deadline = Deadline(ChartState.GRAB_LAPSED, "grace_elapsed", entry_now_s + grace)

    def finish_child(self, ok: bool) -> NoReturn:
        """A child's end: its results to the parent (if its lapse diverged and its episode
        ran to its end, ``ok``), then exit at once (nothing of the parent's is flushed)."""
        try:
            payload = None
            watch = self._parent_watch
            if ok and not self.useless and watch is not None and watch.diverged_k is not None:
                run = self.run
                payload = ForkResult({c: run.serve(c) for c in run.replays}, dict(run.replays))
            view = memoryview(pickle.dumps(payload))
            while view:
                view = view[os.write(self._write_fd, view) :]
            os.close(self._write_fd)
        finally:
            os._exit(0)

    def collect(self) -> None:
        """The parent, after its episode: read and reap every child; :attr:`result` is the
        one that ran on as the other grace's reference (None: none did)."""
        children, self.children = self.children, []
        for pid, fd in children:
            chunks: list[bytes] = []
            try:
                while chunk := os.read(fd, 1 << 16):
                    chunks.append(chunk)
            finally:
                os.close(fd)
                os.waitpid(pid, 0)
            if chunks:
                try:
                    payload = pickle.loads(b"".join(chunks))
                except Exception:  # a child that died mid-write: the sequential way
                    payload = None
                if isinstance(payload, ForkResult):
                    self.result = payload

    def abandon(self) -> None:
        """The parent's episode failed: stop and reap the children."""
        children, self.children = self.children, []
        for pid, fd in children:
            os.close(fd)
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)


_NO_TRUTH: dict[str, Any] = {}


def _r(value: float | None) -> float | None:
    return None if value is None else round(value, 4)


def first_of_each(values: list[float]) -> list[float]:
    """The distinct values in order of first appearance."""
    seen: list[float] = []
    for v in values:
        if not any(v == s for s in seen):
            seen.append(v)
    return seen


def run_person(job: SweepJob, index: int) -> list[EpisodeResult]:
    """Every candidate's episode with person ``index``, from as few simulations as exactness
    allows: a reference per grace value that some candidate still needs (in the order the
    candidates list them), then a full episode for any candidate none of them served."""
    return run_references(job, index)[0]


def run_references(
    job: SweepJob, index: int, margin: bool = False, scenario: Scenario | None = None
) -> tuple[list[EpisodeResult], dict[int, GateReplay]]:
    """:func:`run_person`'s results, and each candidate's gate replay from the reference that
    served it (``margin``: with its closeness to opening, for the falsifier); ``scenario``:
    this person instead of the job's person ``index``."""
    from handover.episode import EpisodeOptions
    from handover.world.sim_params import load_sim_params

    if scenario is None:
        scenario = job.scenario(index)
    period_s = load_sim_params(overrides=scenario.sensor).arm.period_s
    n_cycles = int(round(scenario.time_limit_s / period_s))  # as handover.drive.drive
    delay_s = opening_delay_s(scenario)
    gates = {c: t.apply(job.base_config).gate for c, t in enumerate(job.candidates)}
    window_s = reference_window_s(list(gates.values()))
    results: dict[int, EpisodeResult] = {}
    replays: dict[int, GateReplay] = {}
    pending = list(range(len(job.candidates)))
    graces = first_of_each([t.grace_s for t in job.candidates])
    forked: ForkResult | None = None  # the second grace's reference, forked from the first
    for grace_s in graces:
        if not any(job.candidates[c].grace_s == grace_s for c in pending):
            continue
        if forked is not None:
            run_or_fork: ReferenceRun | ForkResult = forked
        else:
            fork_grace = graces[1] if FORK_REFERENCES and len(graces) == 2 else None
            run = ReferenceRun(
                grace_s,
                {c: (gates[c], job.candidates[c].grace_s) for c in pending},
                delay_s,
                period_s,
                n_cycles,
                reference_window_s=window_s,
                margin=margin,
                fork_grace_s=fork_grace if grace_s == graces[0] else None,
            )
            config = reference_config(job.base_config, grace_s, window_s)
            options = EpisodeOptions(
                controller=config, write=False, progress=False, observer=run, on_loop=run.bind
            )
            _run_reference(scenario, options, run)
            if run.fork is not None:
                forked = run.fork.result
            run_or_fork = run
        for c in list(pending):
            if isinstance(run_or_fork, ForkResult):
                served = run_or_fork.served.get(c)
            else:
                served = run_or_fork.serve(c)
            if served is not None:
                results[c] = EpisodeResult(
                    candidate=c,
                    index=index,
                    scenario=scenario.name,
                    expect=scenario.expect,
                    **asdict(served),
                    source="reference" if job.candidates[c].grace_s == grace_s else "shared",
                )
                replays[c] = run_or_fork.replays[c]
                pending.remove(c)
    for c in pending:
        results[c] = run_task(job, c, index, scenario)
    return [results[c] for c in sorted(results)], replays


def _run_reference(scenario: Scenario, options: Any, run: ReferenceRun) -> None:
    """Run one reference episode; a fork of it (:class:`ReferenceFork`) ends in here, its
    results sent to the parent, and never returns to the caller."""
    from handover.episode import run_episode

    fork = run.fork
    ok = False
    try:
        run_episode(scenario, options)
        ok = True
    finally:
        if fork is not None:
            if fork.is_child:
                fork.finish_child(ok)
            elif ok:
                fork.collect()
            else:
                fork.abandon()
