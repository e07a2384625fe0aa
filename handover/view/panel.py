"""The viewer's side panel: the chart, the gesture, the release gate; and the time slider.

:class:`StatePanel` shows, for one :class:`~handover.view.frame.ViewFrame`, the chart's state,
the detector's current gesture and its class probabilities, what the person does and where
the object is, and the release gate's lift, pull and load share against their thresholds
(with its verdict); between two engaged spells it shows the gate's last reading and when
that was. :class:`PlaybackControls` is a log's time slider, play/pause and speed.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import viser

from handover.view.feed import ViewSetup
from handover.view.frame import ViewFrame
from handover.view.playback import PlayerClock
from perception.gestures import LABELS

BAR_CHARS = 20
#: The panel's order from the top: the title, the playback controls, then the rest.
TITLE_ORDER = -200.0
PLAYBACK_ORDER = -100.0
SPEEDS: tuple[str, ...] = ("0.1x", "0.25x", "0.5x", "1x", "2x", "4x")


def bar(fraction: float, width: int = BAR_CHARS) -> str:
    """A text bar ``width`` characters wide, ``fraction`` (clipped to 0..1) of it filled."""
    if not math.isfinite(fraction):
        fraction = 0.0
    filled = round(min(max(fraction, 0.0), 1.0) * width)
    return "█" * filled + "░" * (width - filled)


def _number(value: Any, unit: str = "", digits: int = 2) -> str:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return "-"
    return f"{value:.{digits}f}{unit}"


def _against(name: str, value: Any, threshold: float | None, unit: str) -> str:
    """``name value / threshold unit bar`` (the bar full at the threshold)."""
    shown = _number(value)
    if threshold is None or threshold <= 0:
        return f"{name:<5} {shown:>6} {unit}"
    fraction = float(value) / threshold if isinstance(value, int | float) else 0.0
    return f"{name:<5} {shown:>6} /{threshold:5.2f} {unit:<1} {bar(fraction, 10)}"


def _kg(mass_kg: float) -> str:
    """Two decimals, without a "-0.00" for an estimate a hair below zero."""
    return f"{0.0 if abs(mass_kg) < 0.005 else mass_kg:.2f}"


def object_status(frame: ViewFrame) -> str:
    if frame.object_dropped:
        return "dropped"
    if frame.object_in_hand:
        return "in the gripper"
    if frame.object_left_q_rad is not None:
        return "with the person"
    return "-"


class StatePanel:
    """The state, gesture and gate read-outs."""

    def __init__(self, gui: viser.GuiApi, setup: ViewSetup) -> None:
        self._setup = setup
        title = f"**{setup.scenario}**" if setup.scenario else "**episode**"
        self._title = gui.add_markdown(title, order=TITLE_ORDER)
        with gui.add_folder("Chart and gesture"):
            self._state = gui.add_markdown("")
            self._probabilities = gui.add_markdown("")
        with gui.add_folder("Release gate"):
            self._gate = gui.add_markdown("")
        self._scenario_title = title

    def show(self, frame: ViewFrame) -> None:
        """Fill the read-outs from ``frame``."""
        self._title.content = f"{self._scenario_title} · t = {frame.t_s:.3f} s"
        person = ", ".join(frame.person_acting) or "-"
        if frame.person_holding:
            person += " (holding)"
        self._state.content = "\n\n".join(
            [
                f"State: **{frame.chart_state or '-'}**",
                f"Gesture: **{frame.gesture}**",
                f"Gripper: {frame.gripper_state} ({frame.gripper_opening:.2f} open)",
                f"Object: {object_status(frame)}; held mass {_kg(frame.held_mass_kg)} kg",
                f"Person: {person}",
            ]
        )
        probs = frame.probabilities or {}
        lines = [
            f"{label:<10} {bar(probs.get(label, 0.0))} {probs.get(label, 0.0):.2f}"
            for label in LABELS
        ]
        self._probabilities.content = "```\n" + "\n".join(lines) + "\n```"
        self._gate.content = self._gate_text(frame)

    def _gate_text(self, frame: ViewFrame) -> str:
        gate, setup = frame.gate, self._setup
        if gate is None:
            return "Not engaged yet: the gate reads once a grab is detected."
        lines = [
            _against("lift", gate.get("lift_n"), setup.min_lift_n, "N"),
            _against("rise", gate.get("lift_rise_n"), setup.fast_rise_n, "N"),
            _against("pull", gate.get("pull_n"), setup.min_pull_n, "N"),
            _against("share", gate.get("load_share"), setup.min_load_share, ""),
            _against("held", gate.get("held_s"), setup.dwell_s, "s"),
        ]
        fast = ""
        if setup.fast_lift_n is not None and setup.fast_window_s is not None:
            fast = (
                f"A lift of {setup.fast_lift_n:.2f} N that rose by the *rise* within "
                f"{setup.fast_window_s * 1000:.0f} ms counts too (a fast take).\n\n"
            )
        verdict = "RELEASE" if gate.get("release") else "hold"
        condition = "met" if gate.get("condition") else "not met"
        when = "" if frame.gate_engaged else f" (last reading, at {frame.gate_t_s:.3f} s)"
        return (
            "```\n"
            + "\n".join(lines)
            + "\n```\n\n"
            + fast
            + f"Grab held: {'yes' if gate.get('grab_held') else 'no'}; condition {condition}; "
            + f"**{verdict}**{when}"
        )


class PlaybackControls:
    """A log's time slider, play/pause and speed, bound to a :class:`PlayerClock`.

    The user's moves act on the clock from viser's callback threads; :meth:`sync` shows the
    clock's time on the slider (the main loop calls it while playing).
    """

    def __init__(self, gui: viser.GuiApi, clock: PlayerClock) -> None:
        self.clock = clock
        self.lock = threading.Lock()
        with gui.add_folder("Playback", order=PLAYBACK_ORDER):  # first, under the title
            self.slider = gui.add_slider(
                "time [s]",
                min=0.0,
                max=max(clock.duration_s, 0.002),
                step=0.002,
                initial_value=0.0,
            )
            self.play = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
            self.speed = gui.add_dropdown("speed", SPEEDS, initial_value="1x")

        @self.slider.on_update
        def _(event: viser.GuiEvent) -> None:
            if event.client is None:  # our own sync, not the user's
                return
            with self.lock:
                self.clock.seek(float(self.slider.value))

        @self.play.on_click
        def _(_: viser.GuiEvent) -> None:
            with self.lock:
                if self.clock.playing:
                    self.clock.pause()
                else:
                    self.clock.play()
            self._show_play_state()

        @self.speed.on_update
        def _(_: viser.GuiEvent) -> None:
            with self.lock:
                self.clock.speed = float(str(self.speed.value).rstrip("x"))

    def _show_play_state(self) -> None:
        playing = self.clock.playing
        self.play.label = "Pause" if playing else "Play"
        self.play.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY

    def sync(self) -> None:
        """Show the clock's time on the slider and its state on the button."""
        self.slider.value = round(self.clock.t_s, 3)  # type: ignore[misc]  # (viser has a setter)
        if (self.play.label == "Pause") != self.clock.playing:
            self._show_play_state()
