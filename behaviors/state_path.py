"""Expected paths through the handover chart: the states an episode must pass through, in
order, and the states it must never enter.

A scenario's ``expect_states`` and ``forbid_states`` (checked by ``handover demo``) and the
test kit's :meth:`behaviors.testing.ControllerRig.assert_path` both come down to
:func:`path_difference`: walk the states entered, in time order, and name the first place
where they differ from what was stated. ``expect_states`` is a subsequence: other states may
come between two expected ones (``["present", "engaged", "releasing"]`` also matches an
episode that lost the grab once and engaged again), but not before the first or out of order.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from behaviors.states import ChartState

#: One entry into a state: (loop time [s], state id).
StateEntry = tuple[float, str]

_KNOWN = frozenset(str(s) for s in ChartState)


def first_unknown_state(names: Sequence[str]) -> tuple[int, str] | None:
    """The index and name of the first of ``names`` that is no state of the handover chart
    (:class:`behaviors.states.ChartState`), or None when every name is one."""
    for i, name in enumerate(names):
        if name not in _KNOWN:
            return i, name
    return None


#: Every state name of the chart, for messages.
STATE_NAMES = ", ".join(str(s) for s in ChartState)


def path_difference(
    entered: Sequence[StateEntry],
    expect_states: Sequence[str] = (),
    forbid_states: Iterable[str] = (),
) -> str | None:
    """The first difference between the states ``entered`` ((t [s], state) in time order,
    the initial ``idle`` included) and the stated path, as one sentence; None when they agree.

    Walking ``entered`` in order: entering a state of ``forbid_states`` is a difference at
    once; otherwise a state equal to the next of ``expect_states`` matches it. An expected
    state never reached (after the one before it) is a difference at the end of the path.
    """
    forbidden = frozenset(forbid_states)
    expected = list(expect_states)
    matched = 0  # how many expected states have been found, in order
    last = -1  # the index in ``entered`` of the last one found
    for i, (t_s, state) in enumerate(entered):
        if state in forbidden:
            return f"forbid_states: entered {state!r} at {t_s:.3f} s (path: {_path(entered)})"
        if matched < len(expected) and state == expected[matched]:
            matched += 1
            last = i
    if matched == len(expected):
        return None
    missing = expected[matched]
    if last < 0:
        return f"expect_states[0]: {missing!r} was never entered; the path: {_path(entered)}"
    t_s, state = entered[last]
    return (
        f"expect_states[{matched}]: {missing!r} was not entered after {state!r} at "
        f"{t_s:.3f} s; from there the path went {_path(entered[last:])}"
    )


def _path(entered: Iterable[StateEntry]) -> str:
    return " -> ".join(state for _, state in entered) or "(no states)"
