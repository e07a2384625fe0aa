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
entering ``engaged``: :func:`behaviors.release_gate.gate_step`, as the controller steps it).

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
that cycle it is served here; otherwise it needs the reference of its own grace value. Any
case not covered (the reference's chart leaving those states while the gripper opens, a
reference stopped before a candidate's opening, an opening after the episode's time limit)
runs the candidate's full episode instead.
The one premise: after the fingers opened, nothing changes the verdict (the object has left;
the fault rules, which "win" in the verdict, are not tripped by the arm retreating without
it). tests/handover/test_tune_shared.py checks the whole against full episodes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from behaviors.config import ControllerConfig, GateThresholds
from behaviors.controller import ControllerOutputs
from behaviors.gate_trackers import DwellTracker
from behaviors.release_gate import gate_step
from behaviors.states import HANDLING, ChartState
from handover.record.cycle import CycleRecord
from handover.tune.population import sample_scenario
from handover.tune.sweep import EpisodeResult, SweepJob, run_task
from handover.world.scenario import Scenario

#: A force no reading reaches (the safety rules fault above 40 N first) [N].
NEVER_N = 1e9
#: The controller's clock slack for deadlines [s] (behaviors.controller._EPS_S).
DEADLINE_SLACK_S = 1e-9
#: Chart events that leave ``grab_lapsed`` before its deadline is checked.
_LAPSE_EXITS = frozenset({"grab", "slip", "touch", "fault_detected", "stop_requested"})


def reference_config(base: ControllerConfig, grace_s: float) -> ControllerConfig:
    """``base`` with ``grace_s`` and a gate that can never release: it needs a lift or a pull
    of :data:`NEVER_N`, far above the force limit at which the safety rules fault first."""
    # Every other gate field (dwell, the onset-lift cap) stays the base's: the reference's
    # recorded gate inputs are then the ones each candidate's own episode would see.
    gate = replace(
        base.gate,
        min_load_share=1.0,
        min_pull_n=NEVER_N,
        min_lift_n=NEVER_N,
        fast_lift_n=NEVER_N,
    )
    return replace(base, gate=gate, gestures=replace(base.gestures, grace_s=grace_s))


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
    """One candidate's release gate over the reference's cycles: its first release cycle."""

    __slots__ = ("thresholds", "_dwell", "release_k")

    def __init__(self, thresholds: GateThresholds) -> None:
        self.thresholds = thresholds
        self._dwell = DwellTracker()
        self.release_k: int | None = None

    def feed(
        self,
        k: int,
        t_s: float,
        entered_engaged: bool,
        gate: tuple[bool, float, float, float, float] | None,
    ) -> bool:
        """Cycle ``k`` (``gate``: the gate's inputs grab held, load share, lift [N], pull [N],
        the lift's rise [N] if the controller evaluated it); returns True on the cycle this
        candidate releases."""
        if self.release_k is not None:
            return False
        if entered_engaged:  # (re-)entered this cycle, before the gate ran: the dwell resets
            self._dwell.reset()
        if gate is None:
            return False
        grab, share, lift, pull, rise = gate
        verdict = gate_step(self._dwell, t_s, grab, share, lift, pull, rise, self.thresholds)
        if verdict.release:
            self.release_k = k
            return True
        return False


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
    gate as they come, and stops the episode once nothing more can be learnt from it."""

    def __init__(
        self,
        reference_grace_s: float,
        candidates: dict[int, tuple[GateThresholds, float]],
        delay_s: float,
        period_s: float,
        n_cycles: int,
    ) -> None:
        self.grace_s = reference_grace_s
        self.n_cycles = n_cycles  # the episode's control cycles at most (its time limit)
        self.delay_s = delay_s
        self.period_s = period_s
        # Candidates that differ only in grace share one replay: same gate, same verdicts.
        unique: dict[GateThresholds, GateReplay] = {}
        for gate, _ in candidates.values():
            if gate not in unique:
                unique[gate] = GateReplay(gate)
        self.replays = {c: unique[gate] for c, (gate, _) in candidates.items()}
        self.grace_of = {c: grace for c, (_, grace) in candidates.items()}
        self.watches = {g: GraceWatch(g, reference_grace_s) for g in set(self.grace_of.values())}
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

    def __call__(self, record: CycleRecord, outputs: ControllerOutputs) -> bool:
        k = len(self.t_s)
        t = record.t_s
        if self.step0 is None:
            self.step0 = int(round(t / self.period_s))
        if outputs.state is ChartState.RELEASING:  # reference_config makes this impossible
            raise RuntimeError("the reference episode released: its gate must never open")
        truth = record.truth or {}
        self.t_s.append(t)
        self.state.append(outputs.state)
        self.holding.append(bool(truth.get("holding", False)))
        self.take_start_s.append(truth.get("take_start_s"))
        sent = outputs.events_sent
        for watch in self._watching:
            watch.feed(k, t, sent)
        g = record.gate
        if sent or g is not None:
            inputs = None
            if g is not None:
                inputs = (
                    bool(g["grab_held"]),
                    float(g["load_share"]),
                    float(g["lift_n"]),
                    float(g["pull_n"]),
                    float(g["lift_rise_n"]),
                )
            entered = "grab" in sent  # only a transition into engaged accepts it
            for replay in self._live:
                if replay.feed(k, t, entered, inputs):
                    self._horizon_k = max(self._horizon_k, self.open_k(k) - 1)
            self._live = [r for r in self._live if r.release_k is None]
        self.final = outputs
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
        release_k = self.replays[candidate].release_k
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
    from handover.episode import EpisodeOptions, run_episode
    from handover.world.sim_params import load_sim_params

    scenario = sample_scenario(job.population, index, job.seed)
    period_s = load_sim_params(overrides=scenario.sensor).arm.period_s
    n_cycles = int(round(scenario.time_limit_s / period_s))  # as handover.drive.drive
    delay_s = opening_delay_s(scenario)
    gates = {c: t.apply(job.base_config).gate for c, t in enumerate(job.candidates)}
    results: dict[int, EpisodeResult] = {}
    pending = list(range(len(job.candidates)))
    for grace_s in first_of_each([t.grace_s for t in job.candidates]):
        if not any(job.candidates[c].grace_s == grace_s for c in pending):
            continue
        run = ReferenceRun(
            grace_s,
            {c: (gates[c], job.candidates[c].grace_s) for c in pending},
            delay_s,
            period_s,
            n_cycles,
        )
        config = reference_config(job.base_config, grace_s)
        options = EpisodeOptions(controller=config, write=False, progress=False, observer=run)
        run_episode(scenario, options)
        for c in list(pending):
            served = run.serve(c)
            if served is not None:
                results[c] = EpisodeResult(
                    candidate=c,
                    index=index,
                    scenario=scenario.name,
                    expect=scenario.expect,
                    **asdict(served),
                    source="reference" if job.candidates[c].grace_s == grace_s else "shared",
                )
                pending.remove(c)
    for c in pending:
        results[c] = run_task(job, c, index)
    return [results[c] for c in sorted(results)]
