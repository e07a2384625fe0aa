"""The handover controller's configuration: frozen, validated dataclasses.

One dataclass per concern (release gate, gesture timing, timeouts, acquire and verify checks,
bumps, the come-closer cue, safety limits, the re-zero at the handover pose, speeds near a
person), gathered in :class:`ControllerConfig`. ``sim_configs/controller.toml`` holds the same
fields with their units; command code loads it with
``handover.config.load_dataclass(ControllerConfig, path)`` (behaviors/ does not import
handover/). Every ``__post_init__`` checks its ranges and raises
:class:`perception.errors.ParameterError` (a ``ValueError`` naming the field and the value;
behaviors/ sits on perception/ and shares its parameter error rather than define another).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from perception.errors import ParameterError

#: Horizontal direction in the base frame (x, y); need not be normalised.
DirectionXY = tuple[float, float]


def _positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
            raise ParameterError(name, value, "must be a finite number > 0")


def _non_negative(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
            raise ParameterError(name, value, "must be a finite number >= 0")


def _fraction(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, int | float) and 0.0 < value <= 1.0):
            raise ParameterError(name, value, "must be a fraction in (0, 1]")


def _count(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ParameterError(name, value, "must be an integer >= 1")


@dataclass(frozen=True, slots=True)
class GateThresholds:
    """When the gripper may open while the person grabs the object (the tuned thresholds).

    Release when a grab is held AND (the person carries at least ``min_load_share`` of the
    payload's weight and has lifted at least ``min_lift_n`` since the grab's onset, while not
    pushing it towards the robot by ``max_push_n`` or more, OR pulls with ``min_pull_n``) and
    that has held for ``dwell_s``. ``min_lift_n`` keeps a light object's share, a newton or two
    within the grip's and the sensor's noise, from opening the gate on its own.
    ``max_push_n``: a hand pushing the object up and into the gripper (a touch from below,
    which the detector may name a grab) lifts it without taking it; a taker lifts or pulls.
    ``max_push_per_lift``: a firm grip's net force wanders by a newton or so horizontally as
    well, towards the robot too, and that held the lift of a real take back (a take lifts
    straight up); so the push may also reach this share of the lift. A touch from below
    within 45 deg of the horizontal pushes at least as much as it lifts: below 1 it still
    counts only while its push (and so its lift) stays under ``max_push_n``.
    ``max_carry_per_weight``: a hand that takes the object carries at most its weight; what
    the wrist reads above that pushes the object up into the fingers (a firm grip's wobble on
    a light object, a touch from below), so the carried force counts up to this multiple of
    the payload's weight and no more (``inf``: no limit). On an object whose weight times
    the limit is under ``min_lift_n`` the lift never reaches it: only the fast take or the
    taker's pull opens the gate.

    ``onset_lift_cap_n``: the lift the controller already reads when it enters ``engaged`` is
    the grip's own doing (a firm squeeze's contact forces wander in direction, so the net force
    has a newton or so in any direction before the person takes anything); up to this much of
    it is subtracted from the lift for the rest of that contact. The cap bounds what a grab
    read late, after the take began, can hide. 0 counts the whole lift, as before.
    ``onset_window_s``: the squeeze, and its wobble, build over the grab's first 150 ms or so;
    the onset is the highest lift read within this long of the contact's first gate reading
    (0: the first reading alone).

    ``fast_lift_n`` / ``fast_rise_n`` / ``fast_window_s``: the fast take. A take is a
    deliberate transfer of weight: it rises at several newtons per second, while a grip's own
    wobble drifts at a fraction of that. So a lift of ``fast_lift_n`` (below ``min_lift_n``)
    also counts when it rose by at least ``fast_rise_n`` over the last ``fast_window_s`` of
    the gate's readings (same share and push rules). ``fast_window_s = 0`` switches it off.
    The rate is 15.5 N/s (0.62 N in 40 ms): at 10 N/s the wobble of a 13-15 N grip passes for
    a take in 3 of 2,000 takers of seed 8, and a 40 ms window lags a take less than a 50 ms
    one for the same margin over what grips do before any take (docs/tuning.md).
    """

    min_load_share: float = 0.1  # [1] share of the payload's weight the person carries
    min_pull_n: float = 3.0  # [N] horizontal pull away from the robot, base frame
    dwell_s: float = 0.02  # [s] how long the condition must hold
    min_lift_n: float = 2.0  # [N] lift gained since the grab's onset, at least this much
    max_push_n: float = 1.0  # [N] the lift counts only while pushed towards the robot by less
    max_push_per_lift: float = 0.5  # [1] ... or by less than this share of the lift
    max_carry_per_weight: float = 1.2  # [1] the carried force counts up to this x the weight
    onset_lift_cap_n: float = 1.0  # [N] at most this much of the onset's lift is discounted
    onset_window_s: float = 0.2  # [s] the onset is the highest lift read within this
    fast_lift_n: float = 1.0  # [N] a lift this high counts if it rose fast:
    fast_rise_n: float = 0.62  # [N] ... by at least this (15.5 N/s)
    fast_window_s: float = 0.04  # [s] ... over this long (0: no fast path)
    sensor_step_k: float = 4.0  # [1] a one-cycle change above k x its RMS is a sensor step
    sensor_step_min_n: float = 0.5  # [N] ... and above this

    def __post_init__(self) -> None:
        _fraction(self, "min_load_share")
        _positive(self, "min_pull_n")
        _non_negative(self, "min_lift_n")
        _positive(self, "max_push_n")
        _non_negative(self, "max_push_per_lift")
        if not self.max_push_per_lift < 1.0:  # at 1 a 45 deg touch from below counts
            raise ParameterError(
                "max_push_per_lift", self.max_push_per_lift, "must be < 1 (a touch from below)"
            )
        carry = self.max_carry_per_weight
        ok = isinstance(carry, int | float) and not isinstance(carry, bool) and carry >= 1.0
        if not ok:  # NaN fails; inf: no limit
            raise ParameterError(
                "max_carry_per_weight",
                self.max_carry_per_weight,
                "must be >= 1 (a taker carries the whole weight)",
            )
        _non_negative(self, "dwell_s")
        _non_negative(self, "onset_lift_cap_n")
        _non_negative(self, "onset_window_s")
        _non_negative(self, "fast_lift_n")
        _positive(self, "fast_rise_n")
        _non_negative(self, "fast_window_s")
        _non_negative(self, "sensor_step_k")
        _positive(self, "sensor_step_min_n")


@dataclass(frozen=True, slots=True)
class GestureTiming:
    """How gesture events are read over time."""

    grace_s: float = 0.2  # [s] after a grab offset: no new contact within it = let go

    def __post_init__(self) -> None:
        _positive(self, "grace_s")


@dataclass(frozen=True, slots=True)
class Timeouts:
    """Deadlines, measured on the loop's clock (never the wall clock)."""

    acquire_s: float = 3.0  # [s] closing + held-mass verification at the pick pose
    present_s: float = 20.0  # [s] no grab within this: retreat with the object (kept)
    release_s: float = 1.5  # [s] the gripper reports fully open within this
    verify_s: float = 1.0  # [s] the load must leave the sensor within this, else close again
    regrasp_s: float = 1.5  # [s] the gripper reports closed again within this, else fault
    #: [s] a motion held for a contact that has not cleared within this ends in ``safe_hold``
    #: (stopped, holding): an arm that starts moving again minutes later surprises people.
    paused_s: float = 30.0

    def __post_init__(self) -> None:
        _positive(self, "acquire_s", "present_s", "release_s", "verify_s", "regrasp_s", "paused_s")


@dataclass(frozen=True, slots=True)
class AcquireCheck:
    """Verifying the grasp by the held-mass estimate before moving."""

    min_mass_kg: float = 0.05  # [kg] below this nothing is held
    mass_tolerance: float = 0.3  # [1] relative error allowed against a given expected mass
    settle_s: float = 0.2  # [s] closed and plausible this long, then averaged this long again

    def __post_init__(self) -> None:
        _positive(self, "min_mass_kg", "settle_s")
        _fraction(self, "mass_tolerance")


@dataclass(frozen=True, slots=True)
class VerifyCheck:
    """Deciding, after the gripper opened, whether the person has the object."""

    settle_s: float = 0.15  # [s] after opening, before the mass estimate is trusted
    left_fraction: float = 0.2  # [1] held mass <= this share of the payload: load has left
    remains_fraction: float = 0.6  # [1] held mass >= this share: still held, close again

    def __post_init__(self) -> None:
        _non_negative(self, "settle_s")
        _fraction(self, "left_fraction", "remains_fraction")
        if self.remains_fraction <= self.left_fraction:
            raise ParameterError(
                "remains_fraction", self.remains_fraction, "must exceed left_fraction"
            )


@dataclass(frozen=True, slots=True)
class BumpConfig:
    """Unexpected contact while the arm moves (transport, retreat)."""

    force_n: float = 8.0  # [N] compensated contact force that counts as a bump
    clear_force_n: float = 3.0  # [N] below this (and no gesture) contact has ended
    clear_s: float = 0.5  # [s] contact must have ended this long before resuming
    max_bumps: int = 3  # the bump that reaches this count aborts to a safe hold

    def __post_init__(self) -> None:
        _positive(self, "force_n", "clear_force_n", "clear_s")
        _count(self, "max_bumps")
        if self.clear_force_n >= self.force_n:
            raise ParameterError("clear_force_n", self.clear_force_n, "must be below force_n")


@dataclass(frozen=True, slots=True)
class CueConfig:
    """A tap while presenting asks the robot to come closer."""

    step_m: float = 0.05  # [m] how far the handover pose moves per tap
    max_cues: int = 3  # taps honoured per episode
    min_force_n: float = 0.5  # [N] weaker taps give no direction: use the person's side

    def __post_init__(self) -> None:
        _positive(self, "step_m", "min_force_n")
        _count(self, "max_cues")
        if self.step_m > 0.2:
            raise ParameterError("step_m", self.step_m, "must be at most 0.2 m near a person")


@dataclass(frozen=True, slots=True)
class SafetyLimits:
    """Fault rules on the raw reading and the compensated force (see behaviors.safety), and
    how many late cycles in a row the loop rides out (``overrun_cycles_max``: a late cycle
    leaves the servo on the last target, which servoJ tolerates; that many in a row stop the
    arm safely, :meth:`behaviors.controller.HandoverController.request_stop`)."""

    force_limit_n: float = 40.0  # [N] compensated contact force norm: above it, fault
    sensor_force_range_n: float = 50.0  # [N] UR5e wrist sensor range, per axis
    sensor_torque_range_nm: float = 10.0  # [Nm] UR5e wrist sensor range, per axis
    saturation_margin: float = 0.95  # [1] |reading| >= margin * range counts as saturated
    frozen_cycles_max: int = 10  # identical raw readings in a row allowed; one more faults
    overrun_cycles_max: int = 2  # late cycles in a row that stop the arm safely

    def __post_init__(self) -> None:
        _positive(self, "force_limit_n", "sensor_force_range_n", "sensor_torque_range_nm")
        _fraction(self, "saturation_margin")
        _count(self, "frozen_cycles_max", "overrun_cycles_max")


@dataclass(frozen=True, slots=True)
class PresentConfig:
    """Holding still at the handover pose."""

    rezero_settle_s: float = 0.3  # [s] still at the pose before re-zeroing the sensor bias
    rezero_max_force_n: float = 2.0  # [N] re-zero only while the contact force is below this

    def __post_init__(self) -> None:
        _non_negative(self, "rezero_settle_s")
        _positive(self, "rezero_max_force_n")


@dataclass(frozen=True, slots=True)
class SpeedLimits:
    """Joint limits for every motion near a person (the loop hands them to Ruckig)."""

    max_velocity_rad_s: float = 0.5  # [rad/s] (UR5e datasheet: 3.14)
    max_acceleration_rad_s2: float = 1.0  # [rad/s^2]
    max_jerk_rad_s3: float = 5.0  # [rad/s^3]

    def __post_init__(self) -> None:
        _positive(self, "max_velocity_rad_s", "max_acceleration_rad_s2", "max_jerk_rad_s3")
        if self.max_velocity_rad_s > math.pi:
            raise ParameterError(
                "max_velocity_rad_s", self.max_velocity_rad_s, "exceeds the UR5e's 3.14 rad/s"
            )


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """Everything the handover controller reads; ``sim_configs/controller.toml`` mirrors it.

    ``person_direction_xy``: where the person stands, as a horizontal direction in the base
    frame; when absent the pull and the default cue direction point away from the robot's
    base (along the flange's horizontal position).
    """

    gate: GateThresholds = field(default_factory=GateThresholds)
    gestures: GestureTiming = field(default_factory=GestureTiming)
    timeouts: Timeouts = field(default_factory=Timeouts)
    acquire: AcquireCheck = field(default_factory=AcquireCheck)
    verify: VerifyCheck = field(default_factory=VerifyCheck)
    bump: BumpConfig = field(default_factory=BumpConfig)
    cue: CueConfig = field(default_factory=CueConfig)
    safety: SafetyLimits = field(default_factory=SafetyLimits)
    present: PresentConfig = field(default_factory=PresentConfig)
    speeds: SpeedLimits = field(default_factory=SpeedLimits)
    person_direction_xy: DirectionXY | None = None

    def __post_init__(self) -> None:
        d = self.person_direction_xy
        if d is not None:
            if len(d) != 2 or not all(math.isfinite(v) for v in d) or math.hypot(*d) < 1e-6:
                raise ParameterError(
                    "person_direction_xy", d, "expected a finite, non-zero (x, y) direction"
                )
        if self.bump.force_n >= self.safety.force_limit_n:
            raise ParameterError(
                "bump.force_n", self.bump.force_n, "must be below safety.force_limit_n"
            )
