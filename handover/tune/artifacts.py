"""The files ``handover tune --out DIR`` writes: the Pareto plot, the recommended controller
configuration, the failing episodes as replayable scenario files, the report."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from behaviors.config import ControllerConfig
from handover.config import to_toml_value
from handover.tune.population import scenario_toml
from handover.tune.report import CandidateMetrics
from handover.tune.sweep import EpisodeResult, SweepJob


def config_toml(config: ControllerConfig, header: str = "") -> str:
    """``config`` as a complete controller TOML file (``load_dataclass(ControllerConfig, ...)``
    reads back an equal object)."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    sections: list[tuple[str, Any]] = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            sections.append((f.name, value))
        elif value is not None:
            lines.append(f"{f.name} = {to_toml_value(value)}")
    for name, section in sections:
        lines += ["", f"[{name}]"]
        for f in dataclasses.fields(section):
            lines.append(f"{f.name} = {to_toml_value(getattr(section, f.name))}")
    return "\n".join(lines) + "\n"


def write_failures(
    out_dir: Path,
    job: SweepJob,
    metrics: list[CandidateMetrics],
    results: list[EpisodeResult],
) -> dict[int, int]:
    """Every failing episode as ``out_dir/failures/cNN/NAME.toml`` (the scenario as ``job``
    ran it) beside that candidate's ``controller.toml``; returns the number of files per
    candidate."""
    population, seed = job.population, job.seed
    counts: dict[int, int] = {}
    for r in results:
        if not r.failed:
            continue
        folder = out_dir / "failures" / f"c{r.candidate:02d}"
        if r.candidate not in counts:
            folder.mkdir(parents=True, exist_ok=True)
            thresholds = metrics[r.candidate].thresholds
            header = f"Candidate c{r.candidate:02d} of handover tune: {thresholds.label()}"
            (folder / "controller.toml").write_text(
                config_toml(thresholds.apply(job.base_config), header)
            )
            counts[r.candidate] = 0
        counts[r.candidate] += 1
        mapping = job.mapping(r.index)
        comment = (
            f"Person {r.index} of population {population.name!r}, seed {seed}: failed with "
            f"candidate c{r.candidate:02d}.\n"
            f"Outcome {r.outcome} (expected {r.expect})"
            + (", released before any load transfer" if r.false_release else "")
            + (f", fault: {r.fault_reason}" if r.fault_reason else "")
            + ".\nReplay: handover demo --scenario THIS_FILE --config controller.toml"
        )
        (folder / f"{mapping['name']}.toml").write_text(scenario_toml(mapping, comment))
    return counts


def plot_pareto(
    metrics: list[CandidateMetrics],
    front: list[int],
    chosen: int,
    path: Path,
    current: int | None = None,
) -> None:
    """Every candidate as a point (PNG): its unsafe rate's 95 % upper bound (drops and false
    releases, Clopper-Pearson) against its median release latency, a line to its p95, the
    kept rate as the colour; a red ring where some episode was unsafe; one label per spot,
    placed so that labels do not overlap; the recommendation (star) and the configuration run
    now (diamond) named."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import colormaps
    from matplotlib.colors import Normalize

    fig, ax = plt.subplots(figsize=(9.0, 6.0), dpi=120)
    n = max(1, metrics[0].episodes)
    plotted = [i for i, m in enumerate(metrics) if m.latency_p50_s is not None]
    kept = [metrics[i].kept_rate * 100 for i in plotted]
    low = min(kept, default=0.0)
    norm = Normalize(vmin=low, vmax=max(max(kept, default=0.0), low + 0.1))
    cmap = colormaps["viridis"]
    spots: dict[tuple[float, float], list[int]] = {}
    for i in plotted:
        m = metrics[i]
        assert m.latency_p50_s is not None and m.latency_p95_s is not None
        x50, x95 = m.latency_p50_s * 1000, m.latency_p95_s * 1000
        y = m.unsafe_rate_upper95 * 100
        colour = cmap(norm(m.kept_rate * 100))
        ax.plot([x50, x95], [y, y], color=colour, alpha=0.35, lw=1.2, zorder=1)
        ax.scatter(
            [x50],
            [y],
            s=70 if i in front else 40,
            color=colour,
            edgecolors="tab:red" if m.unsafe else "black",
            linewidths=1.8 if m.unsafe else 0.5,
            zorder=3,
        )
        spots.setdefault((round(x50, 1), round(y, 4)), []).append(i)
    marks: list[tuple[int, str, dict[str, Any]]] = [
        (chosen, "recommended", {"marker": "*", "s": 380, "color": "gold"})
    ]
    if current is not None:
        marks.append(
            (current, "current", {"marker": "D", "s": 150, "facecolors": "none", "lw": 1.8})
        )
    for i, name, style in marks:
        m = metrics[i]
        if m.latency_p50_s is None:
            continue
        ax.scatter(
            [m.latency_p50_s * 1000],
            [m.unsafe_rate_upper95 * 100],
            edgecolors="black",
            zorder=4 if name == "recommended" else 5,
            label=f"{name} c{i:02d}: {m.thresholds.label()}",
            **style,
        )
    xs = [x for x, _ in spots] or [0.0]
    ys = [y for _, y in spots] or [0.0]
    span_x = max(xs) - min(xs) or 50.0
    span_y = max(ys) - min(ys) or max(max(ys), 0.05)
    ax.set_xlim(min(xs) - 0.08 * span_x, max(xs) + 0.25 * span_x)
    ax.set_ylim(min(ys) - 0.6 * span_y, max(ys) + 0.9 * span_y)
    named = {chosen: "recommended", **({current: "current"} if current is not None else {})}
    _place_labels(fig, ax, spots, named)
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, label="kept rate [%]")
    ax.scatter([], [], color="white", edgecolors="tab:red", lw=1.8, label="red ring: unsafe")
    ax.plot([], [], color="grey", alpha=0.5, label="line: median to p95 latency")
    unplotted = [f"c{i:02d}" for i, m in enumerate(metrics) if m.latency_p50_s is None]
    if unplotted:
        fig.text(0.01, 0.01, "never released (not plotted): " + ", ".join(unplotted), fontsize=7)
    ax.set_xlabel("release latency, median (line to p95) [ms]")
    ax.set_ylabel("unsafe rate, 95 % upper bound [%] (drops and false releases)")
    ax.set_title(f"Release gate candidates over {n} sampled takers")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=1)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _place_labels(
    fig: Any, ax: Any, spots: dict[tuple[float, float], list[int]], named: dict[int, str]
) -> None:
    """One label per spot (the candidates on it), each moved up or down in steps until its
    box overlaps no label placed before it and no point (display coordinates), with a leader
    line when moved; the recommendation and the configuration run now are named."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    to_display = ax.transData.transform
    points = [to_display(xy) for xy in spots]
    placed: list[Any] = []
    for (x, y), members in sorted(spots.items()):
        members.sort()
        names = [f"c{i:02d}" + (f" ({named[i]})" if i in named else "") for i in members]
        text = "\n".join(", ".join(names[j : j + 3]) for j in range(0, len(names), 3))
        bold = any(i in named for i in members)
        for step in range(41):
            # 0, then up and down in turns: +1, -2, +2, -3, +3, ... steps of 11 points (a
            # label above its point, or entirely below it).
            k = (step + 1) // 2
            dy = 0 if step == 0 else (11 * k if step % 2 else -11 * (k + 1))
            label = ax.annotate(
                text,
                (x, y),
                textcoords="offset points",
                xytext=(6, 4 + dy),
                fontsize=7,
                fontweight="bold" if bold else "normal",
                va="bottom",
            )
            box = label.get_window_extent(renderer).expanded(1.05, 1.15)
            hits_label = any(box.overlaps(other) for other in placed)
            hits_point = any(box.contains(px, py) for px, py in points)
            if not hits_label and not hits_point:
                placed.append(box)
                if dy:  # a leader line back to the point (after the box: it is not text)
                    label.remove()
                    ax.annotate(
                        text,
                        (x, y),
                        textcoords="offset points",
                        xytext=(6, 4 + dy),
                        fontsize=7,
                        fontweight="bold" if bold else "normal",
                        va="bottom",
                        arrowprops={"arrowstyle": "-", "color": "grey", "lw": 0.5},
                    )
                break
            label.remove()
