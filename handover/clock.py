"""The control loop's clocks: simulated time, and absolute deadlines for the real arm.

Both expose one small interface (:class:`LoopClock`): ``period_s``, ``t_s`` (seconds since
the episode start), ``wait()`` (end this cycle, start the next), ``overruns`` and
``stats()``.

- :class:`SimClock` advances the episode time by exactly one period per ``wait()``
  (``t_s = cycles * period_s``, no float drift). With ``realtime=True`` it also paces itself
  to the wall clock through a :class:`DeadlineClock`, for watching an episode: the episode
  time, and so every result, is the same either way, as long as the controller is not told of
  ``overrun_cycles_max`` late cycles in a row (then it stops the arm safely).
- :class:`DeadlineClock` keeps absolute ticks on the wall clock (``next_tick += period``,
  as upkie's rate limiter does), so a late cycle never shifts the grid of later ones. A
  ``wait()`` that finds its deadline already passed is an overrun: it is counted, the ticks
  it missed are skipped (never bursted: a servo target per tick, not several at once) and
  the clock re-aligns on the next tick of the grid. It records each cycle's slack (time
  left before the deadline, negative when late) and logs a warning when the measured rate
  over a window falls below 90 % of the target.
"""

from __future__ import annotations

import collections
import logging
import math
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

_LOG = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class ClockStats:
    """A clock's figures so far; slack in seconds (negative = the cycle ran late).

    ``rate_hz`` is the measured cycle rate over the whole run (completed cycles per second
    of clock time); ``skipped_ticks`` the ticks of the grid that no cycle used.
    """

    cycles: int
    overruns: int
    skipped_ticks: int
    slack_median_s: float
    slack_min_s: float
    rate_hz: float
    target_hz: float
    rate_warnings: int

    def as_dict(self) -> dict[str, float | int | None]:
        """The figures as a JSON-ready dict (for ``summary.json``); NaN (no data) is None."""
        values = {
            "cycles": self.cycles,
            "overruns": self.overruns,
            "skipped_ticks": self.skipped_ticks,
            "slack_median_s": self.slack_median_s,
            "slack_min_s": self.slack_min_s,
            "rate_hz": self.rate_hz,
            "target_hz": self.target_hz,
            "rate_warnings": self.rate_warnings,
        }
        return {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in values.items()}


class LoopClock(Protocol):
    """What the control loop needs of a clock."""

    @property
    def period_s(self) -> float: ...

    @property
    def t_s(self) -> float: ...

    @property
    def overruns(self) -> int: ...

    def wait(self) -> float: ...

    def stats(self) -> ClockStats: ...


def _check_period(period_s: float) -> float:
    period = float(period_s)
    if not (math.isfinite(period) and 0.0 < period <= 1.0):
        raise ValueError(f"period_s = {period_s!r}: expected a period in (0, 1] s")
    return period


class DeadlineClock:
    """Absolute-deadline pacing on the wall clock for the real arm.

    ``now`` and ``sleep`` default to :func:`time.perf_counter` and :func:`time.sleep`; a test
    injects its own. The last ``spin_s`` before a deadline are busy-waited, because
    ``time.sleep`` overshoots by tens of microseconds (ur-rtde's ``waitPeriod`` does the
    same). ``window_cycles`` is the number of cycles over which the rate is checked against
    ``warn_below`` x the target; the median slack is over the last ``history`` cycles.
    """

    def __init__(
        self,
        period_s: float,
        *,
        now: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
        spin_s: float = 2e-4,
        warn_below: float = 0.9,
        window_cycles: int = 500,
        history: int = 30_000,
    ) -> None:
        self._period_s = _check_period(period_s)
        if not 0.0 < warn_below <= 1.0:
            raise ValueError(f"warn_below = {warn_below!r}: expected a fraction in (0, 1]")
        if window_cycles < 1 or history < 1:
            raise ValueError("window_cycles and history must be at least 1")
        if not 0.0 <= spin_s < self._period_s:
            raise ValueError(f"spin_s = {spin_s!r}: expected 0 <= spin_s < period_s")
        self._now = now
        self._sleep = sleep
        self._spin_s = spin_s
        self._warn_below = warn_below
        self._window_cycles = window_cycles
        self._t0: float | None = None
        self._next_tick = 0.0
        self._cycles = 0
        self._overruns = 0
        self._skipped = 0
        self._rate_warnings = 0
        self._slack_min_s = math.inf
        self._slacks: collections.deque[float] = collections.deque(maxlen=history)
        self._window_start_t = 0.0
        self._window_start_cycles = 0

    @property
    def period_s(self) -> float:
        return self._period_s

    @property
    def t_s(self) -> float:
        """Seconds since :meth:`start` (0 before it)."""
        return 0.0 if self._t0 is None else self._now() - self._t0

    @property
    def overruns(self) -> int:
        """Cycles whose work ran past their deadline."""
        return self._overruns

    @property
    def skipped_ticks(self) -> int:
        return self._skipped

    def start(self) -> None:
        """Start the grid now: the first deadline is one period from now."""
        self._t0 = self._now()
        self._next_tick = self._t0 + self._period_s
        self._window_start_t = self._t0
        self._window_start_cycles = 0

    def wait(self) -> float:
        """End the cycle: sleep until its deadline (or skip to the next tick when late).

        Returns the cycle's slack [s], negative when it overran. Starts the clock on the
        first call if :meth:`start` was not called.
        """
        if self._t0 is None:
            self.start()
        now = self._now()
        slack_s = self._next_tick - now
        if slack_s < 0.0:
            self._overruns += 1
            missed = math.floor(-slack_s / self._period_s) + 1
            self._skipped += missed
            self._next_tick += missed * self._period_s
        self._sleep_until(self._next_tick)
        self._next_tick += self._period_s
        self._cycles += 1
        self._slacks.append(slack_s)
        self._slack_min_s = min(self._slack_min_s, slack_s)
        if self._cycles - self._window_start_cycles >= self._window_cycles:
            self._check_rate()
        return slack_s

    def _sleep_until(self, deadline: float) -> None:
        remaining = deadline - self._now()
        if remaining > self._spin_s:
            self._sleep(remaining - self._spin_s)
        while self._now() < deadline:
            pass

    def _check_rate(self) -> None:
        now = self._now()
        elapsed_s = now - self._window_start_t
        cycles = self._cycles - self._window_start_cycles
        self._window_start_t = now
        self._window_start_cycles = self._cycles
        if elapsed_s <= 0.0:
            return
        rate_hz = cycles / elapsed_s
        target_hz = 1.0 / self._period_s
        if rate_hz < self._warn_below * target_hz:
            self._rate_warnings += 1
            _LOG.warning(
                "control rate %.1f Hz is below %.0f %% of the target %.1f Hz "
                "(%d overruns, %d skipped ticks so far)",
                rate_hz,
                100.0 * self._warn_below,
                target_hz,
                self._overruns,
                self._skipped,
            )

    def stats(self) -> ClockStats:
        """Overruns, skipped ticks, slack median/min [s] and the measured rate [Hz]."""
        elapsed_s = self.t_s
        median = statistics.median(self._slacks) if self._slacks else math.nan
        return ClockStats(
            cycles=self._cycles,
            overruns=self._overruns,
            skipped_ticks=self._skipped,
            slack_median_s=median,
            slack_min_s=self._slack_min_s if self._cycles else math.nan,
            rate_hz=self._cycles / elapsed_s if elapsed_s > 0.0 else math.nan,
            target_hz=1.0 / self._period_s,
            rate_warnings=self._rate_warnings,
        )


class SimClock:
    """Simulated episode time: each :meth:`wait` advances it by exactly one period.

    ``t_s`` is ``cycles * period_s``. With ``realtime=True`` each ``wait()`` also sleeps to
    an absolute wall-clock deadline (a :class:`DeadlineClock`), for watching; the episode
    time does not depend on it, so results are identical with and without (unless late
    cycles in a row make the controller stop the arm).
    """

    def __init__(self, period_s: float, *, realtime: bool = False) -> None:
        self._period_s = _check_period(period_s)
        self._cycles = 0
        self._wall = DeadlineClock(self._period_s) if realtime else None

    @property
    def period_s(self) -> float:
        return self._period_s

    @property
    def realtime(self) -> bool:
        return self._wall is not None

    @property
    def t_s(self) -> float:
        """Episode time [s]: completed cycles times the period."""
        return self._cycles * self._period_s

    @property
    def cycles(self) -> int:
        return self._cycles

    @property
    def overruns(self) -> int:
        """Wall-clock overruns when pacing in real time; always 0 otherwise."""
        return 0 if self._wall is None else self._wall.overruns

    def wait(self) -> float:
        """Advance the episode time by one period; returns the wall slack [s] (0 if not paced)."""
        self._cycles += 1
        return 0.0 if self._wall is None else self._wall.wait()

    def stats(self) -> ClockStats:
        """The wall-clock figures when paced, else the simulated count at the target rate."""
        if self._wall is not None:
            return self._wall.stats()
        target_hz = 1.0 / self._period_s
        return ClockStats(
            cycles=self._cycles,
            overruns=0,
            skipped_ticks=0,
            slack_median_s=math.nan,
            slack_min_s=math.nan,
            rate_hz=target_hz,
            target_hz=target_hz,
            rate_warnings=0,
        )
