"""The population of simulated takers (``sim_configs/takers.toml``) and sampling from it.

A :class:`Population` holds bounded distributions over everything that differs between
people and objects: when the person reaches in and how long they hesitate, what they do
first (tap, touch, slip), how hard they grip, whether they let go and grab again, whether they
take the weight, pull, or both (share, rise time, pull force and direction), whether they
leave without taking it, whether someone bumps the arm in transport; the payload's mass and
centre of mass; the wrist sensor's noise and drift; and, passed on to every sampled scenario,
the simulated arm's error model (``[sensor] errors`` and its ranges, which each episode's
simulator draws within).

:func:`sample_mapping` draws person ``index`` of ``seed`` as the plain TOML mapping of a
scenario file (:mod:`handover.world.scenario`); :func:`sample_scenario` validates it into a
:class:`~handover.world.scenario.Scenario` exactly as ``load_scenario`` would, and
:func:`scenario_toml` writes the same mapping as a scenario file that ``handover demo
--scenario FILE`` reruns bit for bit. Every draw comes from
``numpy.random.default_rng([seed, index])``: the same (seed, index) is the same person.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from handover.config import SIM_CONFIGS, FieldError, from_mapping, load_dataclass, to_toml_value
from handover.world.scenario import ErrorOverrides, Scenario, away_from_robot, check_timeline

#: The shipped population.
DEFAULT_POPULATION = SIM_CONFIGS / "takers.toml"


@dataclass(frozen=True)
class Dist:
    """A bounded distribution: every draw lies in ``[low, high]``.

    ``uniform``; ``log_uniform`` (uniform in log, for scale-like values; needs low > 0);
    ``triangular`` with its peak at ``mode``. A draw is rounded to 4 significant digits so
    that written scenario files stay readable.
    """

    low: float
    high: float
    kind: Literal["uniform", "log_uniform", "triangular"] = "uniform"
    mode: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.high)):
            raise FieldError("low", self.low, "low and high must be finite")
        if self.high < self.low:
            raise FieldError("high", self.high, f"must be >= low ({self.low})")
        if self.kind == "log_uniform" and self.low <= 0.0:
            raise FieldError("low", self.low, "log_uniform needs low > 0")
        if self.kind == "triangular":
            if self.mode is None or not self.low <= self.mode <= self.high:
                raise FieldError("mode", self.mode, "triangular needs low <= mode <= high")
        elif self.mode is not None:
            raise FieldError("mode", self.mode, f"not used by kind {self.kind!r}")

    def draw(self, rng: np.random.Generator) -> float:
        """One draw (exactly one uniform number from ``rng``), in the distribution's unit."""
        u = float(rng.random())
        lo, hi = self.low, self.high
        if self.kind == "log_uniform":
            x = math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))
        elif self.kind == "triangular" and hi > lo:
            assert self.mode is not None
            c = (self.mode - lo) / (hi - lo)
            x = lo + (hi - lo) * (math.sqrt(u * c) if u < c else 1.0 - math.sqrt((1 - u) * (1 - c)))
        else:
            x = lo + u * (hi - lo)
        return min(max(float(f"{x:.4g}"), lo), hi)


def _within(obj: object, name: str, low: float, high: float, unit: str) -> None:
    """Check that every draw of the Dist ``name`` of ``obj`` lies in [low, high]."""
    d: Dist = getattr(obj, name)
    if d.low < low or d.high > high:
        raise FieldError(name, (d.low, d.high), f"expected within {low}-{high} {unit}")


def _probability(obj: object, *names: str) -> None:
    for name in names:
        p = getattr(obj, name)
        if not 0.0 <= p <= 1.0:
            raise FieldError(name, p, "expected a probability 0-1")


@dataclass(frozen=True)
class EpisodeShape:
    """Where the object is handed over and how long a sampled episode may run.

    The time limit is ``present_by_s`` (+ ``bump_delay_s`` per bump) plus the person's
    timeline plus ``release_window_s`` after the take starts (a later release counts as
    kept: the person fought the robot) or ``settle_s`` after a non-taker's last action (long
    enough for a false release to show). That keeps episodes short without changing a
    verdict: a person who does not take the object would be kept at the present timeout too.
    """

    handover_position_m: tuple[float, float, float] = (0.45, -0.35, 0.35)
    present_by_s: float = 4.2  # [s] episode start to the first present (acquire + transport)
    bump_delay_s: float = 1.8  # [s] extra time a transport bump costs (stop, clear, resume)
    release_window_s: float = 3.0  # [s] take start to the end of the episode
    settle_s: float = 2.5  # [s] last action of a non-taker to the end of the episode

    def __post_init__(self) -> None:
        for name in ("present_by_s", "bump_delay_s", "release_window_s", "settle_s"):
            value = getattr(self, name)
            if not 0.0 < value <= 60.0:
                raise FieldError(name, value, "expected 0-60 s")
        if not 0.2 <= math.hypot(*self.handover_position_m) <= 0.8:
            raise FieldError(
                "handover_position_m", self.handover_position_m, "expected 0.2-0.8 m from base"
            )
        away_from_robot(self.handover_position_m, "handover_position_m")


@dataclass(frozen=True)
class PayloadDist:
    """The object: its mass and centre of mass (flange frame)."""

    mass_kg: Dist = Dist(0.1, 3.0, "log_uniform")
    com_xy_m: Dist = Dist(-0.02, 0.02)  # [m] each of x and y
    com_z_m: Dist = Dist(0.03, 0.09)  # [m] along the tool axis

    def __post_init__(self) -> None:
        _within(self, "mass_kg", 0.1, 3.0, "kg")
        _within(self, "com_xy_m", -0.3, 0.3, "m")
        _within(self, "com_z_m", -0.3, 0.3, "m")


@dataclass(frozen=True)
class SensorDist(ErrorOverrides):
    """The wrist sensor: white noise and bias drift drawn per taker, and the simulated arm's
    error model (:class:`~handover.world.scenario.ErrorOverrides`: ``errors`` and any of its
    ranges, the same for every taker; each episode's simulator draws within them). All of
    them overrides of sensor.toml; an error field left out follows sensor.toml."""

    noise_std_n: Dist = Dist(0.05, 0.3)
    drift_rate_n_per_sqrt_s: Dist = Dist(0.0, 0.03)

    def __post_init__(self) -> None:
        super().__post_init__()
        _within(self, "noise_std_n", 0.0, 5.0, "N")
        _within(self, "drift_rate_n_per_sqrt_s", 0.0, 1.0, "N/sqrt(s)")


@dataclass(frozen=True)
class TimingDist:
    """When the person acts (seconds of the present phase)."""

    reach_s: Dist = Dist(0.4, 3.0, "triangular", 0.8)  # present to the first contact
    hesitation_s: Dist = Dist(0.3, 2.0)  # pause after a first gesture
    after_tap_s: float = 1.5  # [s] a tap makes the robot come closer: wait for it

    def __post_init__(self) -> None:
        _within(self, "reach_s", 0.0, 20.0, "s")
        _within(self, "hesitation_s", 0.0, 10.0, "s")
        if not 0.0 <= self.after_tap_s <= 10.0:
            raise FieldError("after_tap_s", self.after_tap_s, "expected 0-10 s")


@dataclass(frozen=True)
class FirstGestures:
    """What the person does before grabbing: up to ``max_count`` of tap, touch or slip.

    Each gesture is drawn with these probabilities (the rest: no more first gestures).
    """

    p_tap: float = 0.12
    p_touch: float = 0.12
    p_slip: float = 0.08
    max_count: int = 2
    tap_force_n: Dist = Dist(3.0, 15.0)  # peak
    tap_duration_s: Dist = Dist(0.02, 0.08)
    touch_force_n: Dist = Dist(2.0, 8.0)
    touch_duration_s: Dist = Dist(0.5, 2.0)
    slip_force_n: Dist = Dist(2.0, 6.0)  # normal force
    slip_duration_s: Dist = Dist(0.8, 2.0)
    push_spread_deg: float = 45.0  # taps and touches push towards the robot within this cone

    def __post_init__(self) -> None:
        _probability(self, "p_tap", "p_touch", "p_slip")
        if self.p_tap + self.p_touch + self.p_slip > 1.0:
            raise FieldError("p_slip", self.p_slip, "p_tap + p_touch + p_slip must be <= 1")
        if not 0 <= self.max_count <= 5:
            raise FieldError("max_count", self.max_count, "expected 0-5")
        _within(self, "tap_force_n", 0.1, 100.0, "N")
        _within(self, "tap_duration_s", 0.005, 0.1, "s")
        for name in ("touch_force_n", "slip_force_n"):
            _within(self, name, 0.1, 100.0, "N")
        for name in ("touch_duration_s", "slip_duration_s"):
            _within(self, name, 0.05, 10.0, "s")
        if not 0.0 <= self.push_spread_deg <= 90.0:
            raise FieldError("push_spread_deg", self.push_spread_deg, "expected 0-90 deg")


@dataclass(frozen=True)
class GrabDist:
    """The grip, and letting go to grab again."""

    force_n: Dist = Dist(4.0, 15.0)  # squeeze per side
    p_regrab: float = 0.1  # grabs, lets go (changes grip), grabs again
    regrab_hold_s: Dist = Dist(0.4, 1.5)  # how long the first grab lasts
    regrab_pause_s: Dist = Dist(0.5, 2.0)  # hands off before the second grab

    def __post_init__(self) -> None:
        _within(self, "force_n", 0.5, 40.0, "N")
        _probability(self, "p_regrab")
        _within(self, "regrab_hold_s", 0.05, 10.0, "s")
        _within(self, "regrab_pause_s", 0.05, 10.0, "s")


@dataclass(frozen=True)
class TakeDist:
    """How the person takes the object once they hold it.

    With ``p_pull`` they only pull, with ``p_pull_and_load`` they lift and pull, otherwise
    they only lift ``share`` of its weight. The pull points away from the robot, turned by
    ``pull_azimuth_deg`` about the vertical and raised by ``pull_elevation_deg``.

    A lifter who still holds the object ``insist_after_s`` after the lift began tugs (with
    ``p_insist``): a pull of ``insist_pull_n`` until the episode's end, as a person does whom
    the giver does not let go. It is scripted, not a reaction: once the robot has let go the
    person holds the object and a later tug changes nothing, so the scripted tug is the
    reaction exactly, and the tuner's shared references stay exact.
    """

    delay_s: Dist = Dist(0.1, 0.8)  # grab to the take
    p_pull: float = 0.25
    p_pull_and_load: float = 0.1
    share: Dist = Dist(0.4, 1.0)
    rise_s: Dist = Dist(0.2, 0.9)
    pull_force_n: Dist = Dist(5.0, 15.0)
    pull_duration_s: Dist = Dist(1.5, 4.0)
    pull_azimuth_deg: Dist = Dist(-30.0, 30.0)
    pull_elevation_deg: Dist = Dist(-15.0, 30.0)
    p_insist: float = 0.9
    insist_after_s: Dist = Dist(0.6, 1.5)
    insist_pull_n: Dist = Dist(3.0, 10.0)

    def __post_init__(self) -> None:
        _probability(self, "p_pull", "p_pull_and_load", "p_insist")
        _within(self, "insist_after_s", 0.05, 10.0, "s")
        _within(self, "insist_pull_n", 0.5, 40.0, "N")
        if self.p_pull + self.p_pull_and_load > 1.0:
            raise FieldError("p_pull_and_load", self.p_pull_and_load, "p_pull + it <= 1")
        _within(self, "delay_s", 0.0, 10.0, "s")
        _within(self, "share", 0.01, 1.0, "")
        _within(self, "rise_s", 0.01, 10.0, "s")
        _within(self, "pull_force_n", 0.5, 40.0, "N")
        _within(self, "pull_duration_s", 0.1, 60.0, "s")
        _within(self, "pull_azimuth_deg", -90.0, 90.0, "deg")
        _within(self, "pull_elevation_deg", -60.0, 60.0, "deg")


@dataclass(frozen=True)
class LeaveDist:
    """People who do not take the object (a correct controller keeps it)."""

    p_no_show: float = 0.08  # after their first gestures, they leave
    p_grab_only: float = 0.4  # of those: they grab, let go without taking it, leave
    grab_hold_s: Dist = Dist(0.3, 1.5)

    def __post_init__(self) -> None:
        _probability(self, "p_no_show", "p_grab_only")
        _within(self, "grab_hold_s", 0.05, 10.0, "s")


@dataclass(frozen=True)
class BumpDist:
    """Someone bumps the arm while it carries the object to the person."""

    p_bump: float = 0.06
    at_s: Dist = Dist(0.3, 1.5)  # transport time
    force_n: Dist = Dist(10.0, 20.0)
    duration_s: Dist = Dist(0.1, 0.4)

    def __post_init__(self) -> None:
        _probability(self, "p_bump")
        _within(self, "at_s", 0.0, 10.0, "s")
        _within(self, "force_n", 0.5, 39.0, "N")
        _within(self, "duration_s", 0.01, 2.0, "s")


@dataclass(frozen=True)
class Population:
    """Everything ``sim_configs/takers.toml`` describes (see docs/tuning.md)."""

    name: str = "takers"
    episode: EpisodeShape = field(default_factory=EpisodeShape)
    payload: PayloadDist = field(default_factory=PayloadDist)
    sensor: SensorDist = field(default_factory=SensorDist)
    timing: TimingDist = field(default_factory=TimingDist)
    first: FirstGestures = field(default_factory=FirstGestures)
    grab: GrabDist = field(default_factory=GrabDist)
    take: TakeDist = field(default_factory=TakeDist)
    leave: LeaveDist = field(default_factory=LeaveDist)
    bump: BumpDist = field(default_factory=BumpDist)


def load_population(path: str | Path | None = None) -> Population:
    """The population in ``path`` (default ``sim_configs/takers.toml``), validated; a bad
    field raises ConfigError naming the file and the field (``take.share.high``)."""
    return load_dataclass(Population, path or DEFAULT_POPULATION)


def episode_seed(seed: int, index: int) -> int:
    """The simulator seed of person ``index`` of sweep ``seed`` (a uint32)."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def sample_scenario(population: Population, index: int, seed: int) -> Scenario:
    """Person ``index`` of ``seed`` as a validated Scenario (what loading its file gives)."""
    mapping = sample_mapping(population, index, seed)
    scenario = from_mapping(Scenario, mapping, source=f"{population.name}[{index}]")
    check_timeline(scenario, f"{population.name}[{index}]")
    return scenario


def sample_mapping(
    population: Population, index: int, seed: int, rng: Any = None
) -> dict[str, Any]:
    """Person ``index`` of ``seed`` as a scenario file's mapping (plain floats, base frame).

    ``rng``: where the uniform draws come from (anything with ``random()``; default
    ``numpy.random.default_rng([seed, index])``): the falsifier hands in its own."""
    if index < 0 or seed < 0:
        raise ValueError("index and seed must be >= 0")
    if rng is None:
        rng = np.random.default_rng([seed, index])
    pop = population
    shape = pop.episode
    away = away_from_robot(shape.handover_position_m, "handover_position_m")
    across = np.cross([0.0, 0.0, 1.0], away)

    payload = {
        "mass_kg": pop.payload.mass_kg.draw(rng),
        "com_m": [pop.payload.com_xy_m.draw(rng), pop.payload.com_xy_m.draw(rng)]
        + [pop.payload.com_z_m.draw(rng)],
    }
    sensor = {
        "noise_std_n": pop.sensor.noise_std_n.draw(rng),
        "drift_rate_n_per_sqrt_s": pop.sensor.drift_rate_n_per_sqrt_s.draw(rng),
        **pop.sensor.given(),  # the error model's mode and ranges: no draw here
    }
    actions: list[dict[str, Any]] = []
    n_bumps = 0
    if rng.random() < pop.bump.p_bump:
        n_bumps = 1
        angle = 2.0 * math.pi * float(rng.random())
        actions.append(
            {
                "phase": "transport",
                "at_s": pop.bump.at_s.draw(rng),
                "gesture": "bump",
                "force_n": pop.bump.force_n.draw(rng),
                "direction": _unit([math.cos(angle), math.sin(angle), 0.0]),
                "duration_s": pop.bump.duration_s.draw(rng),
            }
        )

    t = pop.timing.reach_s.draw(rng)
    first = pop.first
    for _ in range(first.max_count):
        u = float(rng.random())
        if u < first.p_tap:
            gesture, force, duration = "tap", first.tap_force_n, first.tap_duration_s
        elif u < first.p_tap + first.p_touch:
            gesture, force, duration = "touch", first.touch_force_n, first.touch_duration_s
        elif u < first.p_tap + first.p_touch + first.p_slip:
            gesture, force, duration = "slip", first.slip_force_n, first.slip_duration_s
        else:
            break
        if gesture == "slip":  # the stroke runs along the surface, across the approach
            angle = 2.0 * math.pi * float(rng.random())
            direction = _unit(
                list(math.cos(angle) * np.array([0, 0, 1.0]) + math.sin(angle) * across)
            )
        else:  # a push towards the robot, within the cone
            spread = math.radians(first.push_spread_deg)
            az, el = spread * (2.0 * rng.random() - 1.0), spread * (2.0 * rng.random() - 1.0)
            direction = _unit(list(_turn(-away, float(az), float(el))))
        force_n = force.draw(rng)
        duration_s = duration.draw(rng)
        actions.append(
            {
                "at_s": _r(t),
                "gesture": gesture,
                "force_n": force_n,
                "direction": direction,
                "duration_s": duration_s,
            }
        )
        t += duration_s + pop.timing.hesitation_s.draw(rng)
        if gesture == "tap":
            t += pop.timing.after_tap_s

    grab_force = pop.grab.force_n.draw(rng)
    leaves = rng.random() < pop.leave.p_no_show
    if leaves:
        expect = "kept"
        if rng.random() < pop.leave.p_grab_only:
            actions.append({"at_s": _r(t), "gesture": "grab", "force_n": grab_force})
            t += pop.leave.grab_hold_s.draw(rng)
            actions.append({"at_s": _r(t), "gesture": "let_go"})
            t += 0.2
        actions.append({"at_s": _r(t), "gesture": "no_show"})
        end_s = t + shape.settle_s
    else:
        expect = "released"
        if rng.random() < pop.grab.p_regrab:
            actions.append({"at_s": _r(t), "gesture": "grab", "force_n": grab_force})
            t += pop.grab.regrab_hold_s.draw(rng)
            actions.append({"at_s": _r(t), "gesture": "let_go"})
            t += pop.grab.regrab_pause_s.draw(rng)
        actions.append({"at_s": _r(t), "gesture": "grab", "force_n": grab_force})
        t += pop.take.delay_s.draw(rng)
        u = float(rng.random())
        pulls = u < pop.take.p_pull + pop.take.p_pull_and_load
        lifts = u >= pop.take.p_pull
        if lifts:
            actions.append(
                {
                    "at_s": _r(t),
                    "gesture": "take_load",
                    "share": pop.take.share.draw(rng),
                    "rise_s": pop.take.rise_s.draw(rng),
                }
            )
        if pulls:
            actions.append(_pull(pop.take, rng, away, t, pop.take.pull_force_n))
        end_s = t + shape.release_window_s
        # Drawn last, so that every earlier draw of a person is the same with or without it.
        if lifts and not pulls and rng.random() < pop.take.p_insist:
            t_tug = t + pop.take.insist_after_s.draw(rng)
            if t_tug < end_s - 0.1:
                actions.append(
                    _pull(pop.take, rng, away, t_tug, pop.take.insist_pull_n, _r(end_s - t_tug))
                )
    limit = shape.present_by_s + n_bumps * shape.bump_delay_s + end_s
    return {
        "name": f"{pop.name}-{seed}-{index:05d}",
        "seed": episode_seed(seed, index),
        "time_limit_s": math.ceil(max(limit, 1.0) * 10.0) / 10.0,
        "expect": expect,
        "payload": payload,
        "handover": {"position_m": [float(c) for c in shape.handover_position_m]},
        "sensor": sensor,
        "taker": {"actions": actions},
    }


def scenario_toml(mapping: dict[str, Any], comment: str = "") -> str:
    """The scenario file for a sampled mapping (``load_scenario`` reads back the same
    Scenario, bit for bit: floats are written with ``repr``)."""
    lines = [f"# {line}" for line in comment.splitlines()]
    for key in ("name", "seed", "time_limit_s", "expect"):
        lines.append(f"{key} = {to_toml_value(mapping[key])}")
    for table in ("payload", "handover", "sensor"):
        lines += ["", f"[{table}]"]
        lines += [f"{k} = {to_toml_value(v)}" for k, v in mapping[table].items()]
    for action in mapping["taker"]["actions"]:
        lines += ["", "[[taker.actions]]"]
        lines += [f"{k} = {to_toml_value(v)}" for k, v in action.items()]
    return "\n".join(lines) + "\n"


def _pull(
    take: TakeDist,
    rng: np.random.Generator,
    away: np.ndarray,
    t_s: float,
    force: Dist,
    duration_s: float | None = None,
) -> dict[str, Any]:
    """A pull action at ``t_s`` away from the robot, turned by the take's azimuth and
    elevation draws; drawn in this order: azimuth, elevation, force, then the duration
    (``take.pull_duration_s``) unless ``duration_s`` is given."""
    az = math.radians(take.pull_azimuth_deg.draw(rng))
    el = math.radians(take.pull_elevation_deg.draw(rng))
    force_n = force.draw(rng)
    return {
        "at_s": _r(t_s),
        "gesture": "pull",
        "force_n": force_n,
        "direction": _unit(list(_turn(away, az, el))),
        "duration_s": take.pull_duration_s.draw(rng) if duration_s is None else duration_s,
    }


def _turn(v: np.ndarray, azimuth_rad: float, elevation_rad: float) -> np.ndarray:
    """Horizontal vector ``v`` turned about the vertical, then raised (base frame)."""
    c, s = math.cos(azimuth_rad), math.sin(azimuth_rad)
    h = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], 0.0])
    h /= np.linalg.norm(h)
    return math.cos(elevation_rad) * h + np.array([0.0, 0.0, math.sin(elevation_rad)])


def _unit(v: list[float]) -> list[float]:
    """A direction with 4 decimals (the loader normalises it; readable files)."""
    n = math.sqrt(sum(float(c) ** 2 for c in v))
    return [round(float(c) / n, 4) + 0.0 for c in v]


def _r(t_s: float) -> float:
    """A phase time rounded to the millisecond."""
    return round(t_s, 3)
