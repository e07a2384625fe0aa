"""The simulated person: acts out a scenario's timeline on the object in the robot's hand.

Each action of ``[[taker.actions]]`` becomes contact forces from the touch-synthesis
primitives of :mod:`perception.touch` (the same ones the gesture datasets are made of),
applied at the object (flange/sensor frame) and passed through the simulated arm to the wrist
sensor. Directions come in the base frame and are rotated into the sensor frame when the
action starts (the object's orientation hardly changes while it is presented).

Ground truth lives here and in the simulator, never in the controller: the person *holds*
the object once a grab is active and a ``take_load`` or ``pull`` has begun in that grab.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from handover.world.scenario import TakerAction, TakerSpec
from perception.touch.grab import GrabParams, grab
from perception.touch.slip import SlipParams, slip
from perception.touch.tap import TapParams, tap
from perception.touch.touch import HoldStyle, TouchParams, touch
from perception.touch.trace import ContactTrace
from robot.model import GRAVITY_M_S2

#: Where the person touches the object when the scenario gives no point [m], flange frame:
#: between the gripper's fingertips.
DEFAULT_POINT_M = (0.0, 0.0, 0.16)
#: Thumb-to-fingers distance of a grab around the object [m].
GRAB_SPAN_M = 0.06
#: How long a let_go takes to release the grip and the load [s].
LET_GO_S = 0.15
#: Ramp of a pull's force [s].
PULL_RISE_S = 0.15
#: A grab with no duration and no let_go lasts at most this long [s] (primitive limit).
MAX_GRAB_S = 60.0

#: No contact: shared read-only (0, 3) arrays (speed: most cycles have no contact).
_NO_FORCES = np.zeros((0, 3))
_NO_FORCES.setflags(write=False)
_POINT_ROW_M = np.asarray(DEFAULT_POINT_M, float)[None, :]
_POINT_ROW_M.setflags(write=False)


def _raised_cosine(x: float) -> float:
    """:func:`perception.touch.trace.raised_cosine` of one float, the same bits: the clip in
    Python floats, the cosine still numpy's (numpy's per-call overhead on 0-d arrays is
    several microseconds a call, and this runs several times a cycle during a grab)."""
    return float(0.5 * (1.0 - np.cos(np.pi * min(max(x, 0.0), 1.0))))


@dataclass
class _Active:
    """A running trace: its contact forces start at ``start_s`` (episode time)."""

    action: TakerAction
    trace: ContactTrace
    start_s: float
    end_s: float  # when it stops acting (trace end, or a let_go's ramp end)
    fade_from_s: float = math.inf  # a let_go ramps it down from here

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        i = int(round((t_s - self.start_s) * 500.0))
        if t_s >= self.end_s or i < 0 or i >= self.trace.t_s.shape[0]:
            return None
        if t_s > self.fade_from_s:
            scale = 1.0 - _raised_cosine((t_s - self.fade_from_s) / LET_GO_S)
            return self.trace.forces_n[i] * scale, self.trace.points_m[i]
        return self.trace.forces_n[i], self.trace.points_m[i]  # a scale of 1 changes no bit


@dataclass
class _GrabState:
    """The grab in progress and what the person does with the load in it."""

    start_s: float
    load_started_s: float | None = None  # first take_load or pull inside this grab
    take_share: float = 0.0
    take_rise_s: float = 0.5
    take_start_s: float | None = None
    pull_force_n: float = 0.0
    pull_dir_base: np.ndarray = field(default_factory=lambda: np.zeros(3))
    pull_start_s: float | None = None
    pull_end_s: float = math.inf
    released_at_s: float | None = None  # let_go


class PersonTruth(NamedTuple):
    """What the person is doing at one instant (for judging and the ``/truth`` topic).

    A NamedTuple, not a frozen dataclass: one is built every cycle (~1 us instead of ~6 us).
    """

    grab_active: bool
    holding: bool  # grab active and a take_load or pull has begun in it
    take_start_s: float | None  # first start of take_load or pull in the current grab
    actions: tuple[str, ...]  # the actions acting right now
    left: bool  # no_show: gone


#: The truth while no action acts and no grab was ever made (shared: it is immutable).
_IDLE = PersonTruth(grab_active=False, holding=False, take_start_s=None, actions=(), left=False)
_LEFT = _IDLE._replace(left=True)


class SimulatedPerson:
    """Turns a :class:`TakerSpec` timeline into contact forces on the object, cycle by cycle.

    ``payload_mass_kg`` is the object's true mass (the person feels its real weight when
    taking the load); ``away_dir_base`` the default pull direction (away from the robot).
    """

    def __init__(
        self,
        taker: TakerSpec,
        rng: np.random.Generator,
        payload_mass_kg: float,
        away_dir_base: np.ndarray,
    ) -> None:
        self._rng = rng
        self._mass_kg = payload_mass_kg
        self._away = np.asarray(away_dir_base, float) / np.linalg.norm(away_dir_base)
        self._away_sensor = self._away.copy()
        self._pending = {
            phase: sorted((a for a in taker.actions if a.phase == phase), key=lambda a: a.at_s)
            for phase in ("transport", "present")
        }
        self._phase_start: dict[str, float] = {}
        self._active: list[_Active] = []
        self._grab: _GrabState | None = None
        self._grab_trace: _Active | None = None
        self._left = False
        self._detached = False
        self.history: list[tuple[float, str]] = []  # (t_s, gesture) of every action started
        #: Kept up to date instead of scanning the queues every cycle (speed).
        self._next_due_s = math.inf

    def phase_started(self, phase: str, t_s: float) -> None:
        """The robot entered ``phase`` (transport or present); only the first start counts."""
        self._phase_start.setdefault(phase, t_s)
        self._update_next_due()

    def object_taken(self) -> None:
        """The gripper let go while the person held the object: they walk away with it."""
        self._detached = True

    def step(
        self, t_s: float, rotation_base_sensor: Callable[[], np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Contact forces (K, 3) [N] and points (K, 3) [m], sensor frame, at ``t_s``.

        ``rotation_base_sensor()`` gives the sensor's orientation in the base frame (3, 3); it
        is called only when an action starts or a load force acts (it costs a kinematics call).
        """
        if t_s + 1e-9 >= self._next_due_s:
            self._start_due(t_s, rotation_base_sensor())
        if self._detached or (self._grab is None and not self._active):
            return _NO_FORCES, _NO_FORCES  # nothing acts (most cycles)
        forces: list[np.ndarray] = []
        points: list[np.ndarray] = []
        for active in self._active:
            sample = active.sample(t_s)
            if sample is not None:
                forces.append(sample[0])
                points.append(sample[1])
        load = self._load_force_base(t_s)
        if load is not None:
            forces.append((rotation_base_sensor().T @ load)[None, :])
            points.append(_POINT_ROW_M)
        if any(t_s >= a.end_s for a in self._active):
            self._active = [a for a in self._active if t_s < a.end_s]
        if not forces:
            return _NO_FORCES, _NO_FORCES
        if len(forces) == 1:  # one contact: its rows as they are (the caller only reads)
            return forces[0], points[0]
        return np.concatenate(forces), np.concatenate(points)

    def truth(self, t_s: float) -> PersonTruth:
        """What the person does at ``t_s`` [s]."""
        g = self._grab
        if g is None and not self._active:  # nothing going on (most cycles): no tuple to build
            return _LEFT if self._left else _IDLE
        active_grab = g is not None and (g.released_at_s is None or t_s < g.released_at_s)
        holding = bool(active_grab and g is not None and g.load_started_s is not None)
        names = tuple(a.action.gesture for a in self._active if a.start_s <= t_s < a.end_s)
        if g is not None and g.take_start_s is not None and active_grab:
            names += ("take_load",)
        if g is not None and g.pull_start_s is not None and g.pull_start_s <= t_s < g.pull_end_s:
            names += ("pull",)
        return PersonTruth(
            grab_active=bool(active_grab),
            holding=holding,
            take_start_s=g.load_started_s if g is not None else None,
            actions=names,
            left=self._left,
        )

    # -- internals ---------------------------------------------------------------------------
    def _update_next_due(self) -> None:
        """When the next action of a started phase is due [s] (inf: none, or gone)."""
        self._next_due_s = math.inf
        if self._left:
            return
        for phase, queue in self._pending.items():
            start = self._phase_start.get(phase)
            if start is not None and queue:
                self._next_due_s = min(self._next_due_s, start + queue[0].at_s)

    def _start_due(self, t_s: float, rot: np.ndarray) -> None:
        for phase, queue in self._pending.items():
            start = self._phase_start.get(phase)
            if start is None:
                continue
            while queue and not self._left and start + queue[0].at_s <= t_s + 1e-9:
                action = queue.pop(0)
                self._start(action, start + action.at_s, rot)
        self._update_next_due()

    def _start(self, action: TakerAction, t0: float, rot: np.ndarray) -> None:
        self.history.append((t0, action.gesture))
        g = action.gesture
        point = np.asarray(action.point_m or DEFAULT_POINT_M, float)
        if g == "no_show":
            self._left = True
            self._pending = {k: [] for k in self._pending}
            return
        if g in ("tap", "touch", "slip", "bump"):
            assert action.direction is not None and action.force_n is not None
            assert action.duration_s is not None
            direction = tuple(rot.T @ np.asarray(action.direction))
            self._away_sensor = rot.T @ self._away
            trace = self._contact_trace(action, direction, tuple(point))
            self._active.append(_Active(action, trace, t0, t0 + float(trace.t_s[-1])))
        elif g == "grab":
            assert action.force_n is not None
            duration = min(action.duration_s or MAX_GRAB_S, MAX_GRAB_S)
            # Thumb to fingers across the object, horizontal, perpendicular to "away".
            across_base = np.cross(np.array([0.0, 0.0, 1.0]), self._away)
            params = GrabParams(
                squeeze_force_n=float(action.force_n),
                duration_s=duration,
                axis=tuple(rot.T @ across_base),
                center_m=tuple(point),
                span_m=GRAB_SPAN_M,
                style=HoldStyle(rise_s=0.15, release_s=LET_GO_S),
            )
            trace = grab(params, self._rng)
            active = _Active(action, trace, t0, t0 + float(trace.t_s[-1]))
            self._active.append(active)
            self._grab_trace = active
            self._grab = _GrabState(start_s=t0)
            if action.duration_s is not None:
                self._grab.released_at_s = t0 + action.duration_s
        elif g == "let_go" and self._grab is not None:
            self._grab.released_at_s = t0
            if self._grab_trace is not None:
                self._grab_trace.fade_from_s = t0
                self._grab_trace.end_s = min(self._grab_trace.end_s, t0 + LET_GO_S)
        elif g == "take_load" and self._grab is not None:
            assert action.share is not None and action.rise_s is not None
            self._grab.take_share = float(action.share)
            self._grab.take_rise_s = float(action.rise_s)
            self._grab.take_start_s = t0
            if self._grab.load_started_s is None:
                self._grab.load_started_s = t0
        elif g == "pull" and self._grab is not None:
            assert action.force_n is not None and action.duration_s is not None
            pull_dir = np.asarray(action.direction) if action.direction else self._away
            self._grab.pull_force_n = float(action.force_n)
            self._grab.pull_dir_base = pull_dir / np.linalg.norm(pull_dir)
            self._grab.pull_start_s = t0
            self._grab.pull_end_s = t0 + action.duration_s
            if self._grab.load_started_s is None:
                self._grab.load_started_s = t0

    def _contact_trace(
        self, action: TakerAction, direction: tuple[float, ...], point: tuple[float, ...]
    ) -> ContactTrace:
        force = float(action.force_n or 0.0)
        duration = float(action.duration_s or 0.0)
        d3 = (direction[0], direction[1], direction[2])
        p3 = (point[0], point[1], point[2])
        if action.gesture == "tap":
            return tap(
                TapParams(peak_force_n=force, duration_s=duration, direction=d3, point_m=p3),
                self._rng,
            )
        if action.gesture == "slip":
            # ``direction`` is the hand's motion along the surface; it presses towards the robot.
            stroke = np.asarray(d3)
            normal = -self._away_sensor
            normal = normal - float(normal @ stroke) * stroke
            if np.linalg.norm(normal) < 0.2:
                normal = np.cross(stroke, np.array([0.0, 0.0, 1.0]))
            normal /= np.linalg.norm(normal)
            params = SlipParams(
                normal_force_n=force,
                duration_s=duration,
                normal=(normal[0], normal[1], normal[2]),
                stroke_direction=d3,
                point_m=p3,
            )
            return slip(params, self._rng)
        # touch and bump: a sustained push; a bump rises faster.
        style = HoldStyle(rise_s=0.05, release_s=0.05) if action.gesture == "bump" else HoldStyle()
        return touch(
            TouchParams(force_n=force, duration_s=duration, direction=d3, point_m=p3, style=style),
            self._rng,
        )

    def _load_force_base(self, t_s: float) -> np.ndarray | None:
        """The upward lift and the pull of the current grab [N], base frame, or None."""
        g = self._grab
        if g is None:
            return None
        total = np.zeros(3)
        fade = 1.0
        if g.released_at_s is not None and t_s >= g.released_at_s:
            fade = 1.0 - _raised_cosine((t_s - g.released_at_s) / LET_GO_S)
            if fade <= 0.0:
                return None
        if g.take_start_s is not None and t_s >= g.take_start_s:
            rise = _raised_cosine((t_s - g.take_start_s) / g.take_rise_s)
            total[2] += g.take_share * self._mass_kg * GRAVITY_M_S2 * rise
        if g.pull_start_s is not None and g.pull_start_s <= t_s < g.pull_end_s:
            rise = _raised_cosine((t_s - g.pull_start_s) / PULL_RISE_S)
            total += g.pull_force_n * rise * g.pull_dir_base
        # any() of the floats: np.any costs ~5 us for three values.
        return total * fade if any(total.tolist()) else None
