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
pushes the object up into the fingers); :func:`release_gate` decides from one cycle's
:class:`GateInputs`. What the gate needs to remember from cycle to cycle (the lift at the
grab's onset, the lift's rise, the sensor's steps, how long the condition has held) is kept
by the trackers of :mod:`behaviors.gate_trackers`; :func:`gate_step` advances the dwell of
one of them and decides, as the controller does each cycle.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple, TypeGuard

import numpy as np

from behaviors.config import DirectionXY, GateThresholds

if TYPE_CHECKING:
    from behaviors.gate_trackers import DwellTracker

#: Clock arithmetic slack [s]: a dwell within 1 ns of ``dwell_s`` has reached it.
DWELL_SLACK_S = 1e-9
#: Standard gravity [m/s^2], to weigh what the person carries.
GRAVITY_M_S2 = 9.81


class GateInputs(NamedTuple):
    """One evaluation of the gate (NamedTuples: immutable and cheap, built every cycle).

    ``grab_held``: the detector's current gesture is a grab; ``load_share`` [1]: share of the
    payload's weight the person carries; ``lift_n`` [N]: the upward force the person has
    added since the grab's onset (:class:`~behaviors.gate_trackers.OnsetLift`); ``pull_n``
    [N]: horizontal force away from the robot, base frame; ``held_s`` [s]: how long the
    condition has held (0 on its first cycle); ``lift_rise_n`` [N]: how much ``lift_n`` rose
    over the last ``fast_window_s`` (:class:`~behaviors.gate_trackers.LiftRise`; NaN while
    the gate has not read that long).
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


def gate_step_releases(
    dwell: DwellTracker,
    t_s: float,
    grab_held: bool,
    load_share: float,
    lift_n: float,
    pull_n: float,
    lift_rise_n: float,
    thresholds: GateThresholds,
) -> bool:
    """:func:`gate_step`'s ``release`` alone, without building the inputs and the verdict:
    the same condition, the same dwell step, the same comparison (the tuner replays the gate
    of every candidate on every cycle of its reference episodes and needs only this)."""
    condition = grab_held and (
        _load_ok(load_share, lift_n, pull_n, lift_rise_n, thresholds)
        or pull_n >= thresholds.min_pull_n
    )
    held_s = dwell.update(t_s, condition)
    return condition and held_s >= thresholds.dwell_s - DWELL_SLACK_S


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
