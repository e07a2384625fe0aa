"""Signals that end a command: SIGINT, SIGTERM and SIGHUP become a safe stop, never a lost log.

What ``timeout``, systemd, ``docker stop`` and a terminal send (to the process or to its whole
group) is handled in two ways:

- :func:`handled` (the CLI wraps every command in it) installs one handler for the three
  signals. Outside an episode the handler raises :class:`Interrupted` at once (like Ctrl-C's
  ``KeyboardInterrupt``), so ``finally`` blocks close what is open and the CLI exits with
  ``128 + signal`` (130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP) after one line on stderr.
- Inside :func:`deferred` (a control loop running an episode) the handler only records the
  signal: it is signal-safe and never interrupts a cycle half-way. The drive loop asks
  :func:`stop_reason` once a cycle and hands the request to the controller
  (``HandoverLoop.request_stop``): the arm stops and holds, the gripper stays closed when it
  holds the object, the episode's log and summary are completed, and then the episode raises
  :class:`Interrupted` itself (:func:`raise_if_interrupted`).

A signal ignored when the process started (a background job of a non-interactive shell
ignores SIGINT) stays ignored, as shells expect. Nothing here runs in the simulation path
unless a signal arrives; the tuner's and benchmarks' worker processes never install it.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

#: The signals that stop a command; each exits with 128 + its number.
STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Interrupted(BaseException):  # noqa: N818 - the name says what happened, like KeyboardInterrupt
    """A stop signal ended the command; ``exit_code`` is 128 + the signal's number.

    A ``BaseException`` (like ``KeyboardInterrupt``), so no ``except Exception`` on the way
    swallows it. ``message``: what happened and where the results are (one line)."""

    def __init__(self, signum: int, message: str = "") -> None:
        self.signum = int(signum)
        self.name = signal.Signals(signum).name
        self.exit_code = 128 + self.signum
        self.message = message or f"stopped by {self.name}"
        super().__init__(self.message)


class _State:
    """What the handler knows: whether it is installed, whether an episode defers it, and the
    first signal received (plain attributes: setting one is all a handler does)."""

    installed = False
    defer_depth = 0
    signum: int | None = None


def _handler(signum: int, frame: FrameType | None) -> None:
    del frame
    if _State.signum is None:
        _State.signum = signum
    if _State.defer_depth == 0:
        raise Interrupted(signum)


@contextmanager
def handled() -> Iterator[None]:
    """Install the stop handler for :data:`STOP_SIGNALS` (in the main thread) for the block,
    then restore the previous handlers. Signals ignored at start stay ignored."""
    previous: dict[signal.Signals, object] = {}
    for sig in STOP_SIGNALS:
        current = signal.getsignal(sig)
        if current is signal.SIG_IGN:
            continue
        previous[sig] = current
        signal.signal(sig, _handler)
    _State.installed, _State.signum = True, None
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]
        _State.installed, _State.signum = False, None


@contextmanager
def deferred() -> Iterator[None]:
    """Within the block a stop signal is only recorded (:func:`stop_reason`), not raised."""
    _State.defer_depth += 1
    try:
        yield
    finally:
        _State.defer_depth -= 1


def received() -> int | None:
    """The first stop signal received under :func:`handled`, or None."""
    return _State.signum


def stop_reason() -> str | None:
    """``"SIGTERM"`` (the signal's name) once a stop signal has arrived, else None."""
    signum = _State.signum
    return None if signum is None else signal.Signals(signum).name


def raise_if_interrupted(message: str) -> None:
    """Raise :class:`Interrupted` with ``message`` if a stop signal arrived."""
    signum = _State.signum
    if signum is not None:
        raise Interrupted(signum, message)


def ignore_in_child() -> None:
    """For a helper process (the episode log's writer) that must outlive its group's stop
    signal to finish its work: ignore the stop signals; it ends on its parent's word or death."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
