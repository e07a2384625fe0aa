"""The release gate's memory: what it needs to know of the cycles before this one.

:func:`behaviors.release_gate.release_gate` decides from one cycle's inputs; these trackers
hold the state across cycles that those inputs are made from, each fed one reading a cycle on
the loop's clock and reset by the controller when a new contact or a new stay in ``engaged``
begins. :class:`OnsetLift` discounts the lift that the grip itself makes at the grab's onset
(a take is a change after the grab; a firm grip's wobble is there from the start);
:class:`LiftRise` measures how fast the lift rises; :class:`StepGuard` takes off the part of
the contact force that arrived in sensor steps; :class:`DwellTracker` measures how long the
gate's condition has held.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from behaviors.release_gate import DWELL_SLACK_S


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
    dropped packet changes it in one cycle, and a gate that took it as it came would read a
    2-5 N bias jump during a grab as a lift or a pull and open the gripper on a person who has
    not taken anything. So every cycle the change of the contact force since the last cycle is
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
