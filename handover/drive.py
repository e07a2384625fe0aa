"""Driving the control loop through an episode: zero the sensor, run the cycles, stop.

:func:`drive` is the same for the simulated arm, the real one and a replay: it runs
:meth:`~handover.loop.HandoverLoop.observe` for the start-up zeroing, then
:meth:`~handover.loop.HandoverLoop.cycle` until the controller is done (plus a short tail) or
the time limit, handing each cycle's record to the world (:class:`World`), the tracker, the
progress display, the recorder and an observer, in that order.
"""

from __future__ import annotations

import gc
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, Protocol

from behaviors.controller import ControllerOutputs
from handover.clock import LoopClock
from handover.episode_tracker import EpisodeTracker
from handover.loop import HandoverLoop
from handover.progress import Progress
from handover.record.cycle import CycleRecord

#: Cycles at rest before the controller starts, to zero the sensor (like zeroFtSensor).
ZERO_CYCLES = 100
#: Cycles the episode runs on after the controller finishes (the log shows the end state).
TAIL_CYCLES = 50

#: Called after every control cycle (world and tracker updated) with the cycle's record and
#: the controller's outputs; returning True ends the episode there (the tuner's shared
#: reference episodes). It only reads: the episode up to the stop is unchanged.
CycleObserver = Callable[[CycleRecord, ControllerOutputs], bool]


class World(Protocol):
    """The world around the loop, cycle by cycle: the ground truth each record carries, and
    what acts once the cycle is done (the simulated person, injected faults)."""

    def truth(self, t_s: float) -> dict[str, Any] | None:
        """The ground truth at ``t_s`` [s] (this cycle's reading), or None."""
        ...

    def after_cycle(self, record: CycleRecord) -> None:
        """Act for the coming period on what the cycle did (its record: read only)."""
        ...


@contextmanager
def frozen_heap() -> Iterator[None]:
    """Run the loop without full garbage collections of what existed before it.

    Python's cyclic collector runs its oldest generation over every tracked object: the set-up's
    modules, models and arrays, tens of milliseconds on this machine, and more just after the
    episode log's writer process was forked (each page the collector touches is copied). Such
    a pass lands in whichever control cycle allocates at that moment: cycles of 47-94 ms were
    measured with the log written (3 ms without), a stall that on the real arm misses the
    servo deadline and faults the controller. So everything that exists when the loop starts
    is frozen (``gc.freeze``, which only moves the collector's lists: no pass over the heap)
    and left out of every later collection; the objects the loop creates are still collected
    as usual. On exit they are unfrozen, so a process that runs many episodes (the tuner)
    frees each episode's garbage afterwards.
    """
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def drive(
    loop: HandoverLoop,
    clock: LoopClock,
    time_limit_s: float,
    tracker: EpisodeTracker,
    world: World | None = None,
    recorder: Any = None,
    progress: Progress | None = None,
    observer: CycleObserver | None = None,
    viewer: Any = None,
) -> None:
    """Zero the sensor at rest, then run the loop until the controller is done (plus a short
    tail for the log) or ``time_limit_s``, or until ``observer`` asks to stop. The same for
    the simulated and the real arm. The loop runs in :func:`frozen_heap`. ``viewer``: the
    live viewer's feed, handed every cycle's record after the recorder
    (:attr:`handover.episode.EpisodeOptions.viewer`)."""
    with frozen_heap():
        _drive(loop, clock, time_limit_s, tracker, world, recorder, progress, observer, viewer)


def _drive(
    loop: HandoverLoop,
    clock: LoopClock,
    time_limit_s: float,
    tracker: EpisodeTracker,
    world: World | None,
    recorder: Any,
    progress: Progress | None,
    observer: CycleObserver | None,
    viewer: Any = None,
) -> None:
    backend = loop.backend
    for _ in range(ZERO_CYCLES):
        record = loop.observe()
        if recorder is not None:
            recorder.write(record)
        backend.sync()
        clock.wait()
    loop.zero_sensor()
    if loop.maps_route:  # learned at start-up, nothing held
        for record in loop.map_route():
            if recorder is not None:
                recorder.write(record)
            backend.sync()
            clock.wait()
    truth = world.truth if world is not None else None
    tail = -1
    overrun = False
    overruns_before = clock.overruns
    probe = loop.probe
    for _ in range(int(round(time_limit_s / backend.period_s))):
        record = loop.cycle(cycle_overrun=overrun, truth=truth)
        if world is not None:
            world.after_cycle(record)
        if probe is not None:
            probe.mark("world")  # the simulated world's time: not the controller's
        outputs = loop.last_outputs
        tracker.update(record, outputs.state if outputs is not None else "")
        if progress is not None:
            progress.update(record, tracker.final_state, loop)
        if recorder is not None:
            recorder.write(record)
        if probe is not None:
            probe.mark("record")  # the summary's facts and the log: the cycle's own work
        if viewer is not None:
            viewer.write(record)
        if observer is not None and outputs is not None and observer(record, outputs):
            break
        backend.sync()
        clock.wait()
        overrun = clock.overruns > overruns_before
        overruns_before = clock.overruns
        if tail < 0 and outputs is not None and outputs.done:
            tail = TAIL_CYCLES
        if tail >= 0:
            tail -= 1
            if tail < 0:
                break
