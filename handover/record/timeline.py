"""The episode timeline: one PNG that shows what the controller felt, believed and did.

Four rows on one time axis (episode seconds): the chart's states as coloured spans; the raw
and compensated (contact) force magnitudes [N]; the detector's gesture probabilities as
stacked bands with the detected onsets (▲) and offsets (▽), faded where the detector
reports no gesture (nothing acts on the network's output there); the gripper's opening and
command. Every row carries the release command and the ground-truth take start (from the
``summary`` metadata, or the gripper command when there is no summary), so the release
latency can be read off the figure. When the release gate ran, a fifth row zooms on its
evaluations: the lift and the pull it read against ``min_lift_n`` and ``min_pull_n`` (from
the episode's ``setup`` metadata), shaded where its condition held.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only: never needs a display

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.artist import Artist  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from behaviors.states import ChartState  # noqa: E402
from handover.record.reader import EpisodeLog  # noqa: E402
from perception.gestures import LABELS, GestureEvent  # noqa: E402

_GESTURE_COLOURS = {
    "no_contact": "#d9d9d9",
    "tap": "#fdae61",
    "touch": "#abd9e9",
    "grab": "#1a9641",
    "slip": "#d7191c",
}
#: Chart states by what they mean: moving blues, offering oranges, a person handling the
#: object greens, leaving purples, stopped reds. Other states get the remaining tab20 colours.
_STATE_COLOURS: dict[str, str] = {
    ChartState.IDLE: "#e0e0e0",
    ChartState.ACQUIRE: "#9ecae1",
    ChartState.TRANSPORT: "#c6dbef",
    ChartState.TRANSPORT_PAUSED: "#6baed6",
    ChartState.PRESENT: "#fdd0a2",
    ChartState.APPROACH: "#fdae6b",
    ChartState.ENGAGED: "#a1d99b",
    ChartState.GRAB_LAPSED: "#d9f0a3",
    ChartState.SLIPPING: "#fcbba1",
    ChartState.RELEASING: "#31a354",
    ChartState.VERIFY: "#74c476",
    ChartState.REGRASP: "#fd8d3c",
    ChartState.RETREAT: "#dadaeb",
    ChartState.RETREAT_PAUSED: "#9e9ac8",
    ChartState.DONE: "#bcbddc",
    ChartState.SAFE_HOLD: "#fb6a4a",
    ChartState.FAULT: "#cb181d",
}
_STATE_CMAP = plt.get_cmap("tab20")
#: How much the probability bands fade where the detector reports no gesture.
_IDLE_ALPHA = 0.6
#: Width of one fontsize-9 character as a share of the time axis (15 in figure, ~12 in axes).
_CHAR_WIDTH = 0.0065
_LIFT_COLOUR = "#1a9641"
_PULL_COLOUR = "#d6604d"
#: Gate evaluations further apart than this [s] are separate stays in ``engaged``.
_GATE_GAP_S = 0.005
#: Time shown either side of the gate's evaluations in its zoomed row [s].
_GATE_MARGIN_S = 0.25
_OUTSIDE: dict[str, Any] = {"loc": "upper left", "bbox_to_anchor": (1.005, 1.0), "frameon": False}


def _release_instants(log: EpisodeLog) -> dict[str, float]:
    """Release command, released and take start [s] from the summary, else from the log
    (the take from the simulator's ``/truth``: a kept episode's summary has none)."""
    summary = log.summary
    out: dict[str, float] = {}
    for key in ("t_release_cmd", "t_released", "t_take_start", "t_presented"):
        value = summary.get(key)
        if isinstance(value, int | float) and np.isfinite(value):
            out[key] = float(value)
    if "t_take_start" not in out:  # kept: no release to measure from, but a take (truth)
        takes = [m.get("take_start_s") for _, m in log.truth if isinstance(m, dict)]
        first = next((v for v in takes if isinstance(v, int | float) and np.isfinite(v)), None)
        if first is not None:
            out["t_take_start"] = float(first)
    if "t_release_cmd" not in out and len(log.gripper_cmd_closed) > 1:
        cmd = log.gripper_cmd_closed.astype(int)
        opened = np.flatnonzero(np.diff(cmd) < 0)
        if len(opened):
            out["t_release_cmd"] = float(log.gripper_t_s[opened[0] + 1])
    return out


def _state_spans(log: EpisodeLog, t_end: float) -> list[tuple[float, float, str]]:
    spans = []
    for i, (t0, state) in enumerate(log.states):
        t1 = log.states[i + 1][0] if i + 1 < len(log.states) else t_end
        spans.append((t0, t1, state))
    return spans


def idle_spans(events: list[GestureEvent], t_end: float) -> list[tuple[float, float]]:
    """The spans [s] in which the detector reported no gesture: before the first onset and
    from each offset to the next onset (a revision's offset and onset at one instant leave no
    gap). The network's probabilities run there too, but nothing acts on them: the contact
    gate is closed or the network has not yet named the contact."""
    spans: list[tuple[float, float]] = []
    active = 0
    since: float | None = 0.0
    for event in sorted(events, key=lambda e: (e.t_s, e.kind != "offset")):
        if event.kind == "onset":
            if active == 0 and since is not None and event.t_s > since:
                spans.append((since, event.t_s))
            active += 1
            since = None
        elif active > 0:
            active -= 1
            if active == 0:
                since = event.t_s
    if active == 0 and since is not None and t_end > since:
        spans.append((since, t_end))
    return spans


def _label_states(ax: Axes, spans: list[tuple[float, float, str]], t_end: float) -> None:
    """Each state's name on its span: centred where it fits, otherwise smaller and on
    alternate rows, so that the short states of a handover (engaged, releasing, verify) stay
    readable side by side."""
    char_s = _CHAR_WIDTH * t_end  # one character at fontsize 9 in time units
    row = 0
    for t0, t1, state in spans:
        width = t1 - t0
        if width >= (len(state) + 1) * char_s:
            ax.text((t0 + t1) / 2, 0.5, state, ha="center", va="center", fontsize=9)
            row = 0
        elif width >= 0.004 * t_end:
            y = (0.75, 0.25)[row % 2]
            ax.text(t0 + width / 2, y, state, ha="center", va="center", fontsize=7)
            row += 1


def gate_series(log: EpisodeLog) -> dict[str, np.ndarray]:
    """The release gate's evaluations as arrays: ``t_s`` [s], ``lift_n`` and ``pull_n`` [N]
    and ``condition`` (float 0/1), with a NaN row between evaluations more than two cycles
    apart (separate stays in ``engaged`` draw as separate lines)."""
    rows = [(t, m) for t, m in log.gate if isinstance(m, dict)]
    t = np.array([r[0] for r in rows], dtype=float)

    def column(key: str) -> np.ndarray:
        values = [r[1].get(key) for r in rows]
        return np.array([np.nan if v is None else float(v) for v in values], dtype=float)

    series = {
        "t_s": t,
        "lift_n": column("lift_n"),
        "pull_n": column("pull_n"),
        "condition": column("condition"),
    }
    if len(t) > 1:
        gaps = np.flatnonzero(np.diff(t) > _GATE_GAP_S) + 1
        series = {k: np.insert(v, gaps, np.nan) for k, v in series.items()}
    return series


def _gate_thresholds(log: EpisodeLog) -> dict[str, float]:
    """``min_lift_n``, ``fast_lift_n`` and ``min_pull_n`` of the episode's controller (its
    ``setup`` metadata); those it does not hold are left out."""
    setup = log.metadata.get("setup")
    controller = setup.get("controller") if isinstance(setup, dict) else None
    gate = controller.get("gate") if isinstance(controller, dict) else None
    if not isinstance(gate, dict):
        return {}
    return {
        k: float(gate[k])
        for k in ("min_lift_n", "fast_lift_n", "min_pull_n")
        if isinstance(gate.get(k), int | float)
    }


def _plot_gate(ax: Axes, log: EpisodeLog, instants: dict[str, float]) -> None:
    """The gate's lift and pull against their thresholds, zoomed on its evaluations."""
    g = gate_series(log)
    t = g["t_s"]
    ax.plot(t, g["lift_n"], color=_LIFT_COLOUR, lw=1.4, label="lift since the\ngrab's onset")
    ax.plot(t, g["pull_n"], color=_PULL_COLOUR, lw=1.4, label="pull away from\nthe robot")
    thresholds = _gate_thresholds(log)
    if "min_lift_n" in thresholds:
        ax.axhline(
            thresholds["min_lift_n"], color=_LIFT_COLOUR, ls="--", lw=1.0, label="min_lift_n"
        )
    fast = thresholds.get("fast_lift_n")
    if fast is not None and fast < thresholds.get("min_lift_n", 0.0):
        ax.axhline(fast, color=_LIFT_COLOUR, ls=":", lw=1.0, label="fast_lift_n\n(if rising fast)")
    if "min_pull_n" in thresholds:
        ax.axhline(
            thresholds["min_pull_n"], color=_PULL_COLOUR, ls="--", lw=1.0, label="min_pull_n"
        )
    met = np.nan_to_num(g["condition"]) > 0.5
    if met.any():
        ax.fill_between(
            t,
            0,
            1,
            where=met,
            step="post",
            color="#fee08b",
            alpha=0.7,
            transform=ax.get_xaxis_transform(),
            label="condition held",
            lw=0,
        )
    _mark_instants(ax, instants, label=False)
    finite = t[np.isfinite(t)]
    ax.set_xlim(float(finite[0]) - _GATE_MARGIN_S, float(finite[-1]) + _GATE_MARGIN_S)
    ax.set_ylabel("release gate\n[N]")
    ax.set_xlabel("episode time [s] (zoomed on the gate's evaluations: grab held, engaged)")
    ax.grid(alpha=0.3)
    ax.legend(**_OUTSIDE, fontsize=9)


def _mark_instants(ax: Axes, instants: dict[str, float], label: bool) -> None:
    release = "release command"
    if "t_take_start" in instants and "t_release_cmd" in instants:
        latency_ms = 1e3 * (instants["t_release_cmd"] - instants["t_take_start"])
        release += f"\n({latency_ms:.0f} ms after take start)"
    styles = {
        "t_take_start": ("#7b3294", "--", "take start (truth)"),
        "t_release_cmd": ("#000000", "-", release),
    }
    for key, (colour, style, name) in styles.items():
        if key in instants:
            ax.axvline(instants[key], color=colour, ls=style, lw=1.4, label=name if label else None)


def plot_timeline(log: EpisodeLog, path: str | Path, title: str | None = None) -> Path:
    """Draw the episode's timeline to ``path`` (PNG); returns the path written."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    t = log.t_s
    t_end = float(t[-1]) if len(t) else 1.0
    instants = _release_instants(log)
    if title is None:
        scenario = log.metadata.get("scenario")
        name = scenario.get("name") if isinstance(scenario, dict) else None
        name = name or log.summary.get("scenario") or log.path.parent.name
        outcome = log.summary.get("outcome")
        expected = log.summary.get("expected")
        title = f"Handover episode '{name}'"
        if outcome:
            title += f": {outcome}" + (f" (expected {expected})" if expected else "")
    with_gate = len(log.gate) > 0
    ratios = [0.55, 2.2, 1.6, 1.1] + ([1.5] if with_gate else [])
    fig, axes = plt.subplots(
        len(ratios),
        1,
        figsize=(15, 9 + (2.6 if with_gate else 0.0)),
        gridspec_kw={"height_ratios": ratios},
        constrained_layout=True,
    )
    ax_states, ax_force, ax_probs, ax_grip = axes[:4]
    for ax in (ax_states, ax_force, ax_probs):
        ax.sharex(ax_grip)
        ax.tick_params(labelbottom=False)
    fig.suptitle(title, fontsize=14, fontweight="bold")

    # chart states: one coloured span per state, also shaded faintly behind the force plot
    spans = _state_spans(log, t_end)
    names = list(dict.fromkeys(s for _, _, s in spans))
    colour_of = {
        name: _STATE_COLOURS.get(name, _STATE_CMAP((2 * i + 1) % 20))
        for i, name in enumerate(names)
    }
    for t0, t1, state in spans:
        ax_states.axvspan(t0, t1, color=colour_of[state], alpha=0.9)
        ax_force.axvspan(t0, t1, color=colour_of[state], alpha=0.08)
    _label_states(ax_states, spans, t_end)
    ax_states.set_yticks([])
    ax_states.set_ylabel("chart\nstate", rotation=0, ha="right", va="center")
    _mark_instants(ax_states, instants, label=False)

    # forces
    if len(t):
        raw_n = np.linalg.norm(log.wrench_raw_sensor[:, :3], axis=1)
        contact_n = np.linalg.norm(log.wrench_contact_sensor[:, :3], axis=1)
        ax_force.plot(t, raw_n, color="#999999", lw=0.9, label="|F| raw (sensor)")
        ax_force.plot(t, contact_n, color="#2b83ba", lw=1.2, label="|F| contact\n(compensated)")
    ax_force.set_ylabel("force [N]")
    ax_force.grid(alpha=0.3)
    _mark_instants(ax_force, instants, label=True)
    if ax_force.get_legend_handles_labels()[0]:
        ax_force.legend(**_OUTSIDE, fontsize=9)

    # gesture probabilities as stacked bands, with the detector's events
    if len(log.probabilities_t_s):
        ax_probs.stackplot(
            log.probabilities_t_s,
            log.probabilities.T,
            colors=[_GESTURE_COLOURS[label] for label in LABELS],
            step="post",
            labels=list(LABELS),
        )
        for t0, t1 in idle_spans(log.events, t_end):
            ax_probs.axvspan(t0, t1, color="white", alpha=_IDLE_ALPHA, lw=0)
    for event in log.events:
        colour = _GESTURE_COLOURS[event.gesture.value]
        marker = "^" if event.kind == "onset" else "v"
        ax_probs.plot(
            event.t_s,
            1.04 if event.kind == "onset" else -0.04,
            marker=marker,
            color=colour,
            markeredgecolor="black",
            markerfacecolor=colour if event.kind == "onset" else "white",
            markersize=8,
            clip_on=False,
        )
        ax_probs.axvline(event.t_s, color=colour, lw=0.8, alpha=0.8)
    _mark_instants(ax_probs, instants, label=False)
    ax_probs.set_ylim(0.0, 1.0)
    ax_probs.set_ylabel("gesture\nprobability")
    handles: list[Artist] = [Patch(color=_GESTURE_COLOURS[label], label=label) for label in LABELS]
    handles += [
        Line2D([], [], marker="^", ls="", color="k", label="onset"),
        Line2D([], [], marker="v", ls="", color="k", markerfacecolor="white", label="offset"),
        Patch(color="#999999", alpha=1.0 - _IDLE_ALPHA, label="faded: no gesture\nreported"),
    ]
    ax_probs.legend(handles=handles, **_OUTSIDE, fontsize=9)

    # gripper
    if len(log.gripper_t_s):
        t_grip = np.append(log.gripper_t_s, t_end)
        opening = np.append(log.gripper_opening, log.gripper_opening[-1])
        closed_cmd = np.append(log.gripper_cmd_closed, log.gripper_cmd_closed[-1])
        ax_grip.step(t_grip, opening, where="post", color="#d95f02", lw=1.5, label="opening")
        ax_grip.step(
            t_grip,
            np.where(closed_cmd, 0.0, 1.0),
            where="post",
            color="#555555",
            ls=":",
            lw=1.2,
            label="command",
        )
    _mark_instants(ax_grip, instants, label=False)
    ax_grip.set_ylim(-0.08, 1.12)
    ax_grip.set_yticks([0.0, 1.0], ["closed", "open"])
    ax_grip.set_ylabel("gripper")
    if ax_grip.get_legend_handles_labels()[0]:
        ax_grip.legend(**_OUTSIDE, fontsize=9)
    ax_grip.set_xlabel("episode time [s]")
    ax_grip.set_xlim(0.0, t_end)
    if with_gate:
        _plot_gate(axes[4], log, instants)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
