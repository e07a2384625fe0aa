"""Scenario files (``sim_configs/scenarios/*.toml``): the simulated object, where it is
handed over, the sensor's overrides, the person's timeline and injected sensor faults.

The schema is the product's interface (README, "Scenario format"). Loading validates every
field and the timeline's logic (a pull or take_load only inside a grab, nothing after a
no_show) and fails with the file, the field and the reason before the episode starts.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from behaviors.commands import Outcome
from behaviors.release_gate import away_direction_xy
from behaviors.state_path import STATE_NAMES, first_unknown_state
from handover.config import SIM_CONFIGS, FieldError, from_mapping, load_toml
from handover.errors import ConfigError
from robot.sim.errors import ErrorRanges
from robot.sim.params import ErrorsMode, SensorParams

if TYPE_CHECKING:
    from robot.model import UR5eModel

Phase = Literal["present", "transport"]
ActionGesture = Literal[
    "tap", "touch", "slip", "grab", "pull", "take_load", "let_go", "bump", "no_show"
]
FaultKind = Literal["nan", "stale", "saturate", "spike", "bias_jump", "dropout"]

#: Fields each gesture requires, and fields it accepts (besides phase, at_s, gesture).
_REQUIRED: dict[str, tuple[str, ...]] = {
    "tap": ("force_n", "direction", "duration_s"),
    "touch": ("force_n", "direction", "duration_s"),
    "slip": ("force_n", "direction", "duration_s"),
    "bump": ("force_n", "direction", "duration_s"),
    "grab": ("force_n",),
    "pull": ("force_n", "duration_s"),
    "take_load": ("share", "rise_s"),
    "let_go": (),
    "no_show": (),
}
_ALLOWED: dict[str, tuple[str, ...]] = {
    "tap": ("force_n", "direction", "duration_s", "point_m"),
    "touch": ("force_n", "direction", "duration_s", "point_m"),
    "slip": ("force_n", "direction", "duration_s", "point_m"),
    "bump": ("force_n", "direction", "duration_s", "point_m"),
    "grab": ("force_n", "duration_s", "point_m"),
    "pull": ("force_n", "direction", "duration_s"),
    "take_load": ("share", "rise_s"),
    "let_go": (),
    "no_show": (),
}
_OPTIONAL_FIELDS = ("force_n", "direction", "duration_s", "point_m", "share", "rise_s")

# -- physical bounds of the scenario's numbers (checked at load, with the file and field) --
#: The longest scenario time [s] (a time limit's bound): a time past it never comes.
MAX_TIME_S = 600.0
#: How far from the flange a touch lands or the centre of mass lies [m], per coordinate.
MAX_OBJECT_EXTENT_M = 0.3
#: The largest injected sensor fault [N]: ten times the wrist sensor's +-50 N range (beyond
#: its range a reading only saturates).
MAX_FAULT_MAGNITUDE_N = 500.0
#: The handover pose's horizontal distance from the base's vertical axis, at least [m]: on
#: that axis the shoulder is singular and the person has no side to stand on.
MIN_AXIS_DISTANCE_M = 0.15


def check_reachable(
    position_m: tuple[float, float, float], rpy: tuple[float, float, float]
) -> None:
    """Raise FieldError (``position_m``) unless the UR5e's flange reaches ``position_m``
    [m, base frame] with the orientation ``rpy`` [rad] within its joint limits (the IK the
    episode uses, from its home seed; about 2 ms, once per pose)."""
    reason = _unreachable(tuple(position_m), tuple(rpy))
    if reason is not None:
        raise FieldError("position_m", position_m, reason)


@functools.lru_cache(maxsize=64)
def _unreachable(position_m: tuple[float, ...], rpy: tuple[float, ...]) -> str | None:
    import pinocchio as pin

    from handover.episode import HOME_SEED_RAD
    from robot.errors import RobotUserError
    from robot.ik import solve_ik

    try:
        solve_ik(
            _arm_model(), pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.array(position_m)), HOME_SEED_RAD
        )
    except RobotUserError as exc:
        return f"not reachable by the UR5e's flange ({exc})"
    return None


@functools.lru_cache(maxsize=1)
def _arm_model() -> UR5eModel:
    from robot.model import ROBOTIQ_2F85, UR5eModel

    return UR5eModel(tool=ROBOTIQ_2F85)


@dataclass(frozen=True)
class PayloadSpec:
    """The simulated object's truth; the controller must find it out for itself."""

    mass_kg: float
    com_m: tuple[float, float, float] = (0.0, 0.0, 0.06)  # flange frame

    def __post_init__(self) -> None:
        if not 0.0 < self.mass_kg <= 5.0:
            raise FieldError("mass_kg", self.mass_kg, "expected 0 < mass_kg <= 5 (UR5e payload)")
        if not all(abs(c) <= MAX_OBJECT_EXTENT_M for c in self.com_m):  # NaN fails too
            raise FieldError("com_m", self.com_m, "each coordinate must be within 0.3 m")


@dataclass(frozen=True)
class HandoverSpec:
    """Where the object is presented: flange position in the base frame, gripper orientation."""

    position_m: tuple[float, float, float]
    orientation_rpy: tuple[float, float, float] = (math.pi, 0.0, 0.0)  # gripper pointing down
    #: Where the robot picks the object up and retreats to (flange, base frame [m]); None: the
    #: robot's home (:data:`handover.episode.HOME_POSITION_M`). Equal to ``position_m``, the
    #: object is picked at the handover pose and the transport has no length (the tuner's
    #: presentation episodes, docs/tuning.md).
    pick_position_m: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("position_m", "pick_position_m"):
            position = getattr(self, name)
            if position is None:
                continue
            reach = math.hypot(*position)
            if not 0.2 <= reach <= 0.8:
                raise FieldError(
                    name, position, f"distance {reach:.2f} m from the base, expected 0.2-0.8"
                )
            away_from_robot(position, name)
            off_axis = math.hypot(position[0], position[1])
            if not off_axis >= MIN_AXIS_DISTANCE_M:
                raise FieldError(
                    name,
                    position,
                    f"{off_axis:.3f} m from the base's vertical axis, expected at least "
                    f"{MIN_AXIS_DISTANCE_M} m (the shoulder is singular on it)",
                )
        if not all(abs(a) <= 2.0 * math.pi for a in self.orientation_rpy):
            raise FieldError(
                "orientation_rpy", self.orientation_rpy, "expected angles within +-2 pi rad"
            )
        check_reachable(self.position_m, self.orientation_rpy)


def away_from_robot(position_base_m: tuple[float, float, float], name: str) -> np.ndarray:
    """The unit horizontal direction (3,) [m/m, z = 0, base frame] from the robot's base to
    ``position_base_m``: where a person taking the object there stands and pulls. Raises
    FieldError (``name``) for a position right above or below the base, which has none."""
    away_xy = away_direction_xy(np.asarray(position_base_m, dtype=float), None)
    if away_xy is None:
        raise FieldError(name, position_base_m, "expected a position off the base's vertical")
    return np.r_[away_xy, 0.0]


@dataclass(frozen=True)
class ErrorOverrides:
    """Optional overrides of the simulated arm's error model (``sim_configs/sensor.toml``):
    ``errors`` ("realistic" | "ideal") and any range of :class:`robot.sim.errors.ErrorRanges`
    (same names, same units; a range is ``[low, high]``). None: sensor.toml's."""

    errors: ErrorsMode | None = None
    tool_mass_error: float | None = None  # [1] +- share of the nominal gripper mass
    tool_com_error_m: float | None = None  # [m] +- per axis of its centre of mass
    tool_inertia_error: float | None = None  # [1] +- share of its inertia
    object_size_m: tuple[float, float] | None = None  # [m] the object's box sides
    mounting_deg: tuple[float, float] | None = None  # [deg] sensor frame rotation
    lowpass_hz: tuple[float, float] | None = None  # [Hz] sensor low-pass cut-off
    latency_s: tuple[float, float] | None = None  # [s] sensor latency
    cable_peak_n: tuple[float, float] | None = None  # [N] cable force peak per axis
    cable_peak_nm: tuple[float, float] | None = None  # [Nm] cable torque peak per axis
    vibration_hz: tuple[float, float] | None = None  # [Hz] structural lines
    vibration_n_per_m_s2: tuple[float, float] | None = None  # [N per m/s^2] their amplitude
    ringing_hz: tuple[float, float] | None = None  # [Hz] the arm's mode below the sensor
    ringing_damping: tuple[float, float] | None = None  # [1] its damping ratio
    ringing_gain: tuple[float, float] | None = None  # [N per N] ring per sudden change
    swing_hz: tuple[float, float] | None = None  # [Hz] the hanging cable loop's pendulum
    swing_damping: tuple[float, float] | None = None  # [1] its damping ratio
    swing_kg: tuple[float, float] | None = None  # [kg] its swinging mass

    def __post_init__(self) -> None:
        # Each given range is checked as sensor.toml's would be (ParameterError names it).
        ErrorRanges(**self.given_ranges())

    def given_ranges(self) -> dict[str, Any]:
        """The ranges set here (name -> value), the ones that replace sensor.toml's."""
        return {
            name: getattr(self, name)
            for name in ErrorRanges.field_names()
            if getattr(self, name) is not None
        }

    def given(self) -> dict[str, Any]:
        """Every error-model field set here, as plain TOML values (a scenario's ``[sensor]``)."""
        out: dict[str, Any] = {} if self.errors is None else {"errors": self.errors}
        for name, value in self.given_ranges().items():
            out[name] = list(value) if isinstance(value, tuple) else value
        return out

    def apply(self, sensor: SensorParams, ranges: ErrorRanges) -> tuple[SensorParams, ErrorRanges]:
        """``sensor`` and ``ranges`` with these overrides in place."""
        if self.errors is not None:
            sensor = replace(sensor, errors=self.errors)
        given = self.given_ranges()
        return sensor, (replace(ranges, **given) if given else ranges)


@dataclass(frozen=True)
class SensorOverrides(ErrorOverrides):
    """Optional overrides of the simulated sensor model (sim_configs/sensor.toml): its noise,
    its drift, and the error model's mode and ranges (:class:`ErrorOverrides`)."""

    noise_std_n: float | None = None  # white noise std per force axis [N]
    drift_rate_n_per_sqrt_s: float | None = None  # random-walk scale [N/sqrt(s)]

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.noise_std_n is not None and not 0.0 <= self.noise_std_n <= 5.0:
            raise FieldError("noise_std_n", self.noise_std_n, "expected 0-5 N")
        if (
            self.drift_rate_n_per_sqrt_s is not None
            and not 0.0 <= self.drift_rate_n_per_sqrt_s <= 1.0
        ):
            raise FieldError(
                "drift_rate_n_per_sqrt_s", self.drift_rate_n_per_sqrt_s, "expected 0-1"
            )


@dataclass(frozen=True)
class TakerAction:
    """One action of the simulated person, ``at_s`` seconds after the first start of ``phase``.

    ``direction`` is in the base frame (normalised on load); ``point_m`` in the flange frame.
    """

    at_s: float
    gesture: ActionGesture
    phase: Phase = "present"
    force_n: float | None = None
    direction: tuple[float, float, float] | None = None
    duration_s: float | None = None
    point_m: tuple[float, float, float] | None = None
    share: float | None = None
    rise_s: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.at_s) and 0.0 <= self.at_s <= MAX_TIME_S):
            raise FieldError("at_s", self.at_s, f"expected a time >= 0 s, at most {MAX_TIME_S:g} s")
        if self.point_m is not None and not all(
            abs(c) <= MAX_OBJECT_EXTENT_M for c in self.point_m
        ):
            raise FieldError(
                "point_m", self.point_m, f"each coordinate must be within {MAX_OBJECT_EXTENT_M} m"
            )
        for name in _REQUIRED[self.gesture]:
            if getattr(self, name) is None:
                raise FieldError(name, None, f"required for gesture {self.gesture!r}")
        for name in _OPTIONAL_FIELDS:
            if getattr(self, name) is not None and name not in _ALLOWED[self.gesture]:
                raise FieldError(name, getattr(self, name), f"not used by gesture {self.gesture!r}")
        if self.force_n is not None and not 0.0 < self.force_n <= 100.0:
            raise FieldError("force_n", self.force_n, "expected 0 < force_n <= 100 N")
        if self.duration_s is not None and not 0.0 < self.duration_s <= 120.0:
            raise FieldError("duration_s", self.duration_s, "expected 0 < duration_s <= 120 s")
        if self.share is not None and not 0.0 < self.share <= 1.0:
            raise FieldError("share", self.share, "expected 0 < share <= 1")
        if self.rise_s is not None and not 0.0 < self.rise_s <= 10.0:
            raise FieldError("rise_s", self.rise_s, "expected 0 < rise_s <= 10 s")
        if self.direction is not None:
            norm = math.sqrt(sum(c * c for c in self.direction))
            if not (math.isfinite(norm) and norm > 1e-9):
                raise FieldError("direction", self.direction, "expected a non-zero vector")
            object.__setattr__(self, "direction", tuple(c / norm for c in self.direction))

    @property
    def end_s(self) -> float | None:
        """When the action ends (phase time), or None when it lasts until ended."""
        return None if self.duration_s is None else self.at_s + self.duration_s


@dataclass(frozen=True)
class FaultSpec:
    """A sensor fault injected ``at_s`` seconds after the first start of ``phase``."""

    at_s: float
    kind: FaultKind
    phase: Phase = "present"
    duration_s: float = 0.05
    magnitude: float = 0.0  # N for spike, bias_jump and saturate; unused otherwise

    def __post_init__(self) -> None:
        if not (math.isfinite(self.at_s) and 0.0 <= self.at_s <= MAX_TIME_S):
            raise FieldError("at_s", self.at_s, f"expected a time >= 0 s, at most {MAX_TIME_S:g} s")
        if not 0.0 < self.duration_s <= 60.0:
            raise FieldError("duration_s", self.duration_s, "expected 0 < duration_s <= 60 s")
        if not abs(self.magnitude) <= MAX_FAULT_MAGNITUDE_N:  # NaN fails too
            raise FieldError(
                "magnitude",
                self.magnitude,
                f"expected at most {MAX_FAULT_MAGNITUDE_N:g} N either way (10 x the sensor range)",
            )


@dataclass(frozen=True)
class TakerSpec:
    actions: tuple[TakerAction, ...] = ()


@dataclass(frozen=True)
class Scenario:
    """A complete simulated episode, the outcome it must reach and, optionally, the chart
    states it must pass through in order (``expect_states``; others may come between) and
    those it must never enter (``forbid_states``)."""

    name: str
    seed: int
    time_limit_s: float
    expect: Outcome  # the chart's outcome a correct controller reaches
    payload: PayloadSpec
    handover: HandoverSpec
    sensor: SensorOverrides = SensorOverrides()
    taker: TakerSpec = TakerSpec()
    faults: tuple[FaultSpec, ...] = ()
    expect_states: tuple[str, ...] = ()  # chart state ids, in the order they are entered
    forbid_states: tuple[str, ...] = ()  # chart state ids never to be entered

    def __post_init__(self) -> None:
        if not self.name:
            raise FieldError("name", self.name, "expected a non-empty name")
        for field in ("expect_states", "forbid_states"):
            unknown = first_unknown_state(getattr(self, field))
            if unknown is not None:
                i, state = unknown
                raise FieldError(
                    f"{field}[{i}]", state, f"no state of the chart (states: {STATE_NAMES})"
                )
        both = sorted(set(self.expect_states) & set(self.forbid_states))
        if both:
            raise FieldError("forbid_states", both[0], "also in expect_states")
        if self.seed < 0:
            raise FieldError("seed", self.seed, "expected a seed >= 0")
        if not 1.0 <= self.time_limit_s <= 600.0:
            raise FieldError("time_limit_s", self.time_limit_s, "expected 1-600 s")


def check_timeline(scenario: Scenario, source: str = "") -> None:
    """Check the logic of the person's timeline; raise ConfigError naming the action."""
    for phase in ("present", "transport"):
        indexed = [(i, a) for i, a in enumerate(scenario.taker.actions) if a.phase == phase]
        indexed.sort(key=lambda ia: (ia[1].at_s, ia[0]))
        grab_until: float | None = None  # end of the active grab, inf when open-ended
        left_at: float | None = None
        for i, action in indexed:
            field = f"taker.actions[{i}]"
            if left_at is not None:
                raise ConfigError(
                    source,
                    field,
                    f"{action.gesture!r} at {action.at_s} s comes after a no_show at {left_at} s",
                )
            active = grab_until is not None and action.at_s < grab_until
            if action.gesture == "grab":
                grab_until = math.inf if action.end_s is None else action.end_s
            elif action.gesture in ("pull", "take_load"):
                if not active:
                    raise ConfigError(
                        source,
                        f"{field}.gesture",
                        f"{action.gesture!r} at {action.at_s} s needs an active grab",
                    )
            elif action.gesture == "let_go":
                if not active:
                    raise ConfigError(
                        source,
                        f"{field}.gesture",
                        f"'let_go' at {action.at_s} s without an active grab",
                    )
                grab_until = action.at_s
            elif action.gesture == "no_show":
                left_at = action.at_s
        if phase == "transport":
            for i, a in indexed:
                if a.gesture in ("grab", "pull", "take_load", "let_go"):
                    raise ConfigError(
                        source,
                        f"taker.actions[{i}].phase",
                        f"{a.gesture!r} is a present-phase action",
                    )


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a scenario by shipped name (``cooperative``) or by file path, validated."""
    path = resolve_scenario_path(name_or_path)
    data = load_toml(path)
    scenario = from_mapping(Scenario, data, source=str(path))
    check_timeline(scenario, str(path))
    return scenario


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A shipped scenario name maps to ``sim_configs/scenarios/NAME.toml``; else a path."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or candidate.exists():
        if not candidate.exists():
            raise ConfigError(str(candidate), "(file)", "no such scenario file")
        return candidate
    shipped = SIM_CONFIGS / "scenarios" / f"{name_or_path}.toml"
    if not shipped.exists():
        names = ", ".join(shipped_scenarios())
        raise ConfigError(str(name_or_path), "--scenario", f"no such scenario (shipped: {names})")
    return shipped


def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``sim_configs/scenarios``."""
    return sorted(p.stem for p in (SIM_CONFIGS / "scenarios").glob("*.toml"))


def with_seed(scenario: Scenario, seed: int | None) -> Scenario:
    """The scenario with another seed (``--seed``), or itself."""
    return scenario if seed is None else replace(scenario, seed=seed)


def grab_only_scenario(
    fault: FaultSpec, mass_kg: float, seed: int, time_limit_s: float = 14.0
) -> Scenario:
    """A person who grabs the presented object and never takes it, while the wrist sensor
    shows ``fault``: whatever the sensor does, the gripper must stay closed (``kept``).

    The grab squeezes 8 N per side for 4 s from 1 s into ``present``, at the handover pose
    (0.45, -0.35, 0.35) m (base frame), on an object of ``mass_kg`` [kg] whose centre of mass
    is 6 cm along the flange's z. Named ``grab_only_<fault kind>``; checked like a file.
    """
    scenario = Scenario(
        name=f"grab_only_{fault.kind}",
        seed=seed,
        time_limit_s=time_limit_s,
        expect="kept",
        payload=PayloadSpec(mass_kg=mass_kg, com_m=(0.0, 0.0, 0.06)),
        handover=HandoverSpec(position_m=(0.45, -0.35, 0.35)),
        taker=TakerSpec(
            actions=(TakerAction(at_s=1.0, gesture="grab", force_n=8.0, duration_s=4.0),)
        ),
        faults=(fault,),
    )
    check_timeline(scenario)
    return scenario
