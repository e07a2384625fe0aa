"""The release gate: may the gripper open now? A pure function of what the person does.

Human givers begin releasing at the taker's first contact and let go as the taker takes the
load. The robot's gripper is binary, so the gate opens it once the person shows they carry the
object: a grab is held AND (the person carries at least ``min_load_share`` of the payload's
weight and has lifted at least ``min_lift_n`` newtons since the grab's onset, or
``fast_lift_n`` that rose by ``fast_rise_n`` within ``fast_window_s`` (a take's pace, not a
grip's drift), without pushing the object towards the robot by ``max_push_n`` or more, OR
pulls horizontally away from the robot with at least ``min_pull_n``) and that has held for
``dwell_s``. See docs/chart.md for the reasoning behind the defaults.

:func:`load_share`, :func:`carried_force_n` and :func:`pull_force_n` turn the compensated force
and the held-mass estimate into the gate's inputs; :func:`carried_limit_n` credits the carried
force up to ``max_carry_per_weight`` times the payload's weight (a hand carries the weight, more
pushes the object up into the fingers); :class:`OnsetLift` discounts the lift that
the grip itself makes at the grab's onset (a take is a change after the grab; a firm grip's
wobble is there from the start); :class:`LiftRise` measures how fast the lift rises;
:class:`DwellTracker` measures how long the condition has
held on the loop's clock; :func:`release_gate` decides.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple, TypeGuard

import numpy as np

from behaviors.config import DirectionXY, GateThresholds

#: Clock arithmetic slack [s]: a dwell within 1 ns of ``dwell_s`` has reached it.
DWELL_SLACK_S = 1e-9
#: Standard gravity [m/s^2], to weigh what the person carries.
GRAVITY_M_S2 = 9.81


class GateInputs(NamedTuple):
    """One evaluation of the gate (NamedTuples: immutable and cheap, built every cycle).

    ``grab_held``: the detector's current gesture is a grab; ``load_share`` [1]: share of the
    payload's weight the person carries; ``lift_n`` [N]: the upward force the person has added
    since the grab's onset (:class:`OnsetLift`); ``pull_n`` [N]:
    horizontal force away from the robot, base frame; ``held_s`` [s]: how long the condition
    has held (0 on its first cycle); ``lift_rise_n`` [N]: how much ``lift_n`` rose over the
    last ``fast_window_s`` (:class:`LiftRise`; NaN while the gate has not read that long).
    """

    grab_held: bool
    load_share: float
    lift_n: float
    pull_n: float
    held_s: float
    lift_rise_n: float = math.nan


class GateVerdict(NamedTuple):
    """The gate's decision and why, for the chart's guard and the episode log."""

    release: bool
    condition: bool  # grab held and (load share or pull) reached, regardless of dwell
    grab_held: bool
    load_share: float
    lift_n: float
    load_share_reached: bool  # the share and the lift since the onset reached, no push
    pull_n: float
    pull_reached: bool
    held_s: float
    lift_rise_n: float  # [N] the lift's rise over the fast path's window (NaN: not yet)

    def as_dict(self) -> dict[str, float | bool]:
        """Return the verdict as a plain dict (for the recorder's ``gate`` field)."""
        return self._asdict()


def _load_ok(
    load_share: float,
    lift_n: float,
    pull_n: float,
    lift_rise_n: float,
    thresholds: GateThresholds,
) -> bool:
    """The load path: the share and the lift reached (``min_lift_n``, or ``fast_lift_n``
    risen by ``fast_rise_n`` over the fast window) while the person does not push the object
    towards the robot by ``max_push_n`` or ``max_push_per_lift`` of the lift, whichever is
    larger: a touch from below pushes it up as well as in, and a detector that names it a
    grab must not read that as a take."""
    return (
        load_share >= thresholds.min_load_share
        and (
            lift_n >= thresholds.min_lift_n
            or (
                lift_n >= thresholds.fast_lift_n
                and lift_rise_n >= thresholds.fast_rise_n
                and thresholds.fast_window_s > 0.0
            )
        )
        and not pushed(lift_n, pull_n, thresholds)
    )


def pushed(lift_n: float, pull_n: float, thresholds: GateThresholds) -> bool:
    """True when the person presses the object towards the robot (``-pull_n`` [N]) by
    ``max_push_n`` or more, and by ``max_push_per_lift`` of the lift ``lift_n`` [N] or more:
    then the lift does not count (a touch from below, not a take). A NaN pull is pushed."""
    return not -pull_n < max(thresholds.max_push_n, thresholds.max_push_per_lift * lift_n)


def gate_condition(
    grab_held: bool,
    load_share: float,
    lift_n: float,
    pull_n: float,
    thresholds: GateThresholds,
    lift_rise_n: float = math.nan,
) -> bool:
    """Return True when a grab is held and the load (share and the lift since the grab's
    onset, or a lower lift that rose fast, no push towards the robot) or the pull reaches its
    minimum. NaN values never satisfy the condition.
    """
    return grab_held and (
        _load_ok(load_share, lift_n, pull_n, lift_rise_n, thresholds)
        or pull_n >= thresholds.min_pull_n
    )


def release_gate(state: GateInputs, thresholds: GateThresholds) -> GateVerdict:
    """Return the verdict: release when the condition holds and has held for ``dwell_s``."""
    share_ok = _load_ok(state.load_share, state.lift_n, state.pull_n, state.lift_rise_n, thresholds)
    pull_ok = state.pull_n >= thresholds.min_pull_n
    return _verdict(state, share_ok, pull_ok, thresholds)


def _verdict(
    state: GateInputs, share_ok: bool, pull_ok: bool, thresholds: GateThresholds
) -> GateVerdict:
    condition = state.grab_held and (share_ok or pull_ok)
    return GateVerdict(
        release=condition and state.held_s >= thresholds.dwell_s - DWELL_SLACK_S,
        condition=condition,
        grab_held=state.grab_held,
        load_share=state.load_share,
        lift_n=state.lift_n,
        load_share_reached=share_ok,
        pull_n=state.pull_n,
        pull_reached=pull_ok,
        held_s=state.held_s,
        lift_rise_n=state.lift_rise_n,
    )


def gate_step(
    dwell: DwellTracker,
    t_s: float,
    grab_held: bool,
    load_share: float,
    lift_n: float,
    pull_n: float,
    lift_rise_n: float,
    thresholds: GateThresholds,
) -> GateVerdict:
    """One cycle of the gate at ``t_s`` [s]: the condition (evaluated once), ``dwell``
    advanced on it, and the verdict, the same as :func:`release_gate` of these inputs with
    the dwell's ``held_s``. The controller and the tuner's replay both step the gate so."""
    share_ok = _load_ok(load_share, lift_n, pull_n, lift_rise_n, thresholds)
    pull_ok = pull_n >= thresholds.min_pull_n
    held_s = dwell.update(t_s, grab_held and (share_ok or pull_ok))
    state = GateInputs(grab_held, load_share, lift_n, pull_n, held_s, lift_rise_n)
    return _verdict(state, share_ok, pull_ok, thresholds)


def _known_mass(expected_mass_kg: float | None) -> TypeGuard[float]:
    """True for a payload mass [kg] the gate can weigh against: finite and positive."""
    return expected_mass_kg is not None and math.isfinite(expected_mass_kg) and expected_mass_kg > 0


def load_share(held_mass_kg: float, expected_mass_kg: float | None) -> float:
    """Return the share [0, 1] of the payload's weight the person carries.

    ``1 - held_mass / expected_mass``, clipped to [0, 1]; 0 when the payload mass is unknown,
    not positive or either value is not finite (an unknown share never opens the gate).
    """
    if not _known_mass(expected_mass_kg):
        return 0.0
    if not math.isfinite(held_mass_kg):
        return 0.0
    return min(1.0, max(0.0, 1.0 - held_mass_kg / expected_mass_kg))


def carried_force_n(held_mass_kg: float, expected_mass_kg: float | None) -> float:
    """Return the upward force [N] the person applies to the payload: its weight minus the
    weight the gripper still holds, ``(expected_mass - held_mass) * g``.

    Not clipped (a person pushing the object up gives more than its weight; pressing it down,
    less than 0); 0 when the payload mass is unknown, not positive or either value is not
    finite, like :func:`load_share`.
    """
    if not _known_mass(expected_mass_kg):
        return 0.0
    if not math.isfinite(held_mass_kg):
        return 0.0
    return (expected_mass_kg - held_mass_kg) * GRAVITY_M_S2


def carried_limit_n(expected_mass_kg: float | None, thresholds: GateThresholds) -> float:
    """The most [N] of :func:`carried_force_n` the gate credits: ``max_carry_per_weight``
    times the payload's weight. A hand that takes the object carries its weight; what the
    wrist reads above that pushes the object up into the fingers (a firm grip's wobble on a
    light object, a touch from below) and is no take. ``inf`` when the payload mass is
    unknown (the share is 0 then, so the load path is shut anyway). Callers take
    ``min(carried, limit)``, the reading first: a NaN reading stays NaN."""
    if not _known_mass(expected_mass_kg):
        return math.inf
    return thresholds.max_carry_per_weight * expected_mass_kg * GRAVITY_M_S2


class OnsetLift:
    """The lift a grab shows from its onset, which the grip itself makes, and the lift since.

    A firm squeeze's contact forces wander in direction, so the net force of a grab carries a
    newton or so in any direction, upward included, before the person takes anything: on a
    0.1 kg object that is its whole weight. The squeeze builds over the grab's first 150 ms or
    so, and its wobble with it. A take is a change after the grab. So the highest reading of
    a contact's first ``window_s`` (from the controller's first gate evaluation after entering
    ``engaged`` since the detector last reported no contact), clipped to ``[0, cap_n]``, is
    subtracted from every reading of that contact. The cap bounds what a grab read late,
    after the take began, can hide; a lift read downward at the onset is not added.
    ``window_s = 0``: the first reading alone is the onset.
    """

    __slots__ = ("_onset_n", "_start_s")

    def __init__(self) -> None:
        self._onset_n: float | None = None
        self._start_s = 0.0

    @property
    def onset_n(self) -> float | None:
        """The discounted onset lift [N], or None before the contact's first reading."""
        return self._onset_n

    def reset(self) -> None:
        """Forget the onset (the contact ended: the next grab is a new one)."""
        self._onset_n = None

    def settled(self, t_s: float, window_s: float) -> bool:
        """True once the onset can no longer change: ``window_s`` [s] after the contact's
        first reading (:meth:`update` at ``t_s`` uses the same boundary)."""
        return self._onset_n is not None and not t_s - self._start_s < window_s

    def update(
        self, carried_n: float, cap_n: float, t_s: float = 0.0, window_s: float = 0.0
    ) -> float:
        """Return the lift [N] gained since the onset: ``carried_n`` (:func:`carried_force_n`)
        minus the onset's. The first call after :meth:`reset` starts the onset window at
        ``t_s`` [s]; less than ``window_s`` after it every reading (clipped to ``[0, cap_n]``, a
        non-finite one counting as 0) may raise the onset, and the rest is returned."""
        onset = self._onset_n
        if onset is None or t_s - self._start_s < window_s:
            reading = min(max(carried_n, 0.0), cap_n) if math.isfinite(carried_n) else 0.0
            if onset is None:
                self._start_s = t_s
                onset = reading
            elif reading > onset:
                onset = reading
            self._onset_n = onset
        return carried_n - onset


class LiftRise:
    """How much the gate's lift rose over the last ``window_s`` of its readings.

    A take moves weight from the gripper to the hand at several newtons per second (the
    simulated population's takes rise over 0.2-0.9 s); the wobble of a grip that takes nothing
    drifts at a fraction of that. The rise is the newest lift minus the newest reading at least
    ``window_s`` older (on a regular cycle: exactly that many cycles back), and NaN until the
    gate has read that long since :meth:`reset`. The controller resets it on entering
    ``engaged`` (as the dwell) and while the grab's onset window is open: a squeeze that
    builds raises its own wobble quickly (person 1835 of seed 7: 2.4 N in 150 ms), so only
    a rise after the onset has settled is a take's.
    """

    __slots__ = ("_t_s", "_lift_n")

    def __init__(self) -> None:
        self._t_s: deque[float] = deque()
        self._lift_n: deque[float] = deque()

    def reset(self) -> None:
        """Forget the readings (a new stay in ``engaged``)."""
        self._t_s.clear()
        self._lift_n.clear()

    def update(self, lift_n: float, t_s: float, window_s: float) -> float:
        """Push this cycle's lift [N] at ``t_s`` [s]; return its rise [N] over ``window_s``
        (NaN before a reading that old, or for a non-positive window)."""
        if window_s <= 0.0:
            return math.nan
        times, lifts = self._t_s, self._lift_n
        times.append(t_s)
        lifts.append(lift_n)
        # Keep the newest reading at least window_s old at the front, and nothing older.
        while len(times) > 1 and t_s - times[1] >= window_s - DWELL_SLACK_S:
            times.popleft()
            lifts.popleft()
        if t_s - times[0] >= window_s - DWELL_SLACK_S:
            return lift_n - lifts[0]
        return math.nan


class StepGuard:
    """Sensor steps are not a take: the part of the contact force that arrived in steps.

    A person's hand builds force over tens of milliseconds (the takes in the simulated
    population rise over 0.2-0.9 s; from one 2 ms cycle to the next a grab's net force
    changes by a few times the sensor noise at most). A wrist sensor's bias jump, a spike or a
    dropped packet changes it in one cycle, and before this guard the gate read a 2-5 N bias
    jump during a grab as a lift or a pull and opened the gripper on a person who had not
    taken anything. So every cycle the change of the contact force since the last cycle is
    compared with ``max(min_n, k x`` its running RMS``)``; a larger change is a step, and the
    steps since the contact's onset (:meth:`reset`) are summed (base frame, (3,) [N]) and
    taken off the force the gate reads: :meth:`pull_force` for the pull, and for the lift the
    same sum low-passed like the loop's held-mass estimate (first order, per-cycle ``gain``),
    so that the correction matches what that estimate shows of the steps
    (:meth:`lift_correction_n`). A spike's rise and fall cancel; a bias jump stays discounted
    until the contact ends. The sum starts afresh on a cycle without contact once no step has
    come for ``hold_cycles``: a bias jump while nobody touches makes the detector see a
    contact within a few cycles, and that phantom stays discounted until it clears, so a grab
    made later on top of it does not read it as lift or pull. ``k = 0`` switches the guard off.

    The RMS is an exponential mean over about ``rms_cycles`` (0.5 s at 500 Hz) of the squared
    changes, each clipped to the current threshold, so one step cannot raise it much but a
    noisier signal (the arm moving) raises it within a second. ``gain`` may be set later
    (the loop's held-mass filter, :attr:`gain`).
    """

    __slots__ = (
        "_k",
        "_min_n",
        "gain",
        "_rms_gain",
        "_ms",
        "_last",
        "_sum",
        "_lift_filt_n",
        "_hold",
        "_since_step",
        "steps",
    )

    def __init__(
        self,
        k: float,
        min_n: float,
        gain: float,
        rms_cycles: float = 250.0,
        hold_cycles: int = 50,
    ) -> None:
        self._k = float(k)
        self._min_n = float(min_n)
        #: The held-mass estimate's low-pass gain per cycle, which the lift correction copies.
        self.gain = float(gain)
        self._rms_gain = 1.0 / float(rms_cycles)
        self._ms = (self._min_n / self._k) ** 2 if self._k > 0.0 else 0.0
        self._last: tuple[float, float, float] | None = None
        self._sum = [0.0, 0.0, 0.0]
        self._lift_filt_n = 0.0
        self._hold = int(hold_cycles)
        self._since_step = self._hold  # cycles since the last step
        #: Steps found since the last :meth:`reset`.
        self.steps = 0

    def reset(self) -> None:
        """A new contact: nothing of its force has come in steps yet."""
        self._sum = [0.0, 0.0, 0.0]
        self._lift_filt_n = 0.0
        self.steps = 0

    @property
    def offset_n(self) -> tuple[float, float, float]:
        """The steps' sum since the last reset [N], base frame."""
        return (self._sum[0], self._sum[1], self._sum[2])

    def update(self, fx: float, fy: float, fz: float, contact: bool = True) -> bool:
        """Push this cycle's contact force [N] (base frame) and whether the detector sees a
        contact; return True if the force stepped."""
        last = self._last
        self._last = (fx, fy, fz)
        stepped = False
        if last is not None and self._k > 0.0:
            dx, dy, dz = fx - last[0], fy - last[1], fz - last[2]
            d2 = dx * dx + dy * dy + dz * dz
            if math.isfinite(d2):
                threshold = max(self._min_n, self._k * math.sqrt(self._ms))
                t2 = threshold * threshold
                if d2 > t2:
                    stepped = True
                    self._since_step = -1
                    self.steps += 1
                    self._sum[0] += dx
                    self._sum[1] += dy
                    self._sum[2] += dz
                self._ms += self._rms_gain * (min(d2, t2) - self._ms)
            else:  # a faulty reading (the safety rules fault on it): start afresh after it
                self._last = None
        if self._since_step < self._hold:
            self._since_step += 1
        elif not contact and self.steps:  # quiet, nobody touches: nothing to discount
            self.reset()
        self._lift_filt_n += self.gain * (self._sum[2] - self._lift_filt_n)
        return stepped

    def lift_correction_n(self) -> float:
        """The upward force [N] the held-mass estimate shows of the steps: subtract it from
        :func:`carried_force_n`."""
        return self._lift_filt_n

    def pull_force(self, force_base_n: np.ndarray) -> np.ndarray:
        """The contact force without its steps [N] (3,), base frame."""
        s = self._sum
        return np.array([force_base_n[0] - s[0], force_base_n[1] - s[1], force_base_n[2] - s[2]])


def away_direction_xy(
    flange_position_base_m: np.ndarray, person_direction_xy: DirectionXY | None
) -> np.ndarray | None:
    """Return the unit horizontal direction (2,) towards the person, base frame.

    The configured ``person_direction_xy`` when given; otherwise away from the robot's base
    (the base frame's origin) along the flange's horizontal position. None when neither is
    defined (flange right above the base and no configured side).
    """
    if person_direction_xy is not None:
        d = np.asarray(person_direction_xy, dtype=float)
    else:
        d = np.asarray(flange_position_base_m, dtype=float)[:2]
    norm = float(np.hypot(d[0], d[1]))
    if not math.isfinite(norm) or norm < 1e-6:
        return None
    return d / norm


def pull_force_n(force_base_n: np.ndarray, direction_xy: np.ndarray | None) -> float:
    """Return the pull [N]: the horizontal contact force along ``direction_xy``, base frame.

    ``force_base_n`` is the compensated force the environment (the person) exerts on the tool,
    in the base frame; a person pulling the object away from the robot gives a positive pull.
    0 without a direction.
    """
    if direction_xy is None:
        return 0.0
    f = np.asarray(force_base_n, dtype=float)
    return float(f[0] * direction_xy[0] + f[1] * direction_xy[1])


class DwellTracker:
    """How long the gate condition has held, on the loop's clock."""

    __slots__ = ("_since_s",)

    def __init__(self) -> None:
        self._since_s: float | None = None

    def reset(self) -> None:
        """Forget the running interval (on entering engaged)."""
        self._since_s = None

    def update(self, t_s: float, condition: bool) -> float:
        """Return how long [s] ``condition`` has held up to ``t_s`` (0 when it does not hold)."""
        if not condition:
            self._since_s = None
            return 0.0
        if self._since_s is None:
            self._since_s = t_s
        return t_s - self._since_s
