"""The files ``handover tune --out DIR`` writes: the Pareto plot, the recommended controller
configuration, the failing episodes as replayable scenario files, the report."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from behaviors.config import ControllerConfig
from handover.config import to_toml_value
from handover.tune.population import Population, sample_mapping, scenario_toml
from handover.tune.report import CandidateMetrics
from handover.tune.sweep import EpisodeResult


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
    population: Population,
    seed: int,
    metrics: list[CandidateMetrics],
    base_config: ControllerConfig,
    results: list[EpisodeResult],
) -> dict[int, int]:
    """Every failing episode as ``out_dir/failures/cNN/NAME.toml`` beside that candidate's
    ``controller.toml``; returns the number of files per candidate."""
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
                config_toml(thresholds.apply(base_config), header)
            )
            counts[r.candidate] = 0
        counts[r.candidate] += 1
        mapping = sample_mapping(population, r.index, seed)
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
    """Unsafe and kept episodes against release latency, one point per candidate (PNG);
    a star for the recommendation, a diamond for ``current`` (the configuration run now)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.5, 6.0), dpi=120)
    n = max(1, metrics[0].episodes)
    points: list[tuple[float, float, str]] = []
    for i, m in enumerate(metrics):
        if m.latency_p50_s is None or m.latency_p95_s is None:
            continue
        x50, x95 = m.latency_p50_s * 1000, m.latency_p95_s * 1000
        y = (m.unsafe + m.kept) / n * 100
        on_front = i in front
        colour = "tab:red" if m.unsafe else "tab:blue"
        ax.plot([x50, x95], [y, y], color=colour, alpha=0.35, lw=1.5)
        ax.scatter(
            [x50],
            [y],
            s=60 if on_front else 36,
            facecolors=colour if on_front else "none",
            edgecolors=colour,
            zorder=3,
        )
        points.append((x50, y, f"c{i:02d}"))
    _label_groups(ax, points)
    # Per marked candidate: its name and marker style (a star: recommended; a hollow
    # diamond: the configuration swept from).
    marks: list[tuple[int, str, dict[str, Any]]] = [
        (chosen, "recommended", {"marker": "*", "s": 320, "color": "gold", "zorder": 4})
    ]
    if current is not None:
        diamond = {"marker": "D", "s": 110, "facecolors": "none", "linewidths": 1.8, "zorder": 5}
        marks.append((current, "current", diamond))
    for i, name, style in marks:
        m = metrics[i]
        if m.latency_p50_s is not None:
            ax.scatter(
                [m.latency_p50_s * 1000],
                [(m.unsafe + m.kept) / n * 100],
                edgecolors="black",
                label=f"{name} c{i:02d}: {m.thresholds.label()}",
                **style,
            )
    ax.scatter([], [], color="tab:blue", label="no drop or false release")
    ax.scatter([], [], color="tab:red", label="some drops or false releases")
    ax.scatter([], [], facecolors="none", edgecolors="grey", label="hollow: off the Pareto front")
    ax.plot([], [], color="grey", alpha=0.5, label="line: median to p95 latency")
    unplotted = [f"c{i:02d}" for i, m in enumerate(metrics) if m.latency_p50_s is None]
    if unplotted:
        fig.text(0.01, 0.01, "never released (not plotted): " + ", ".join(unplotted), fontsize=7)
    ax.set_xlabel("release latency, median (line to p95) [ms]")
    ax.set_ylabel("failed episodes: dropped, false release or kept [%]")
    ax.set_title(f"Release gate candidates over {n} sampled takers")
    ax.grid(True, alpha=0.3)
    top = max((y for _, y, _ in points), default=0.0)
    ax.set_ylim(-0.5, top * 1.12 + 1.0)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _label_groups(ax: Any, points: list[tuple[float, float, str]]) -> None:
    """One label per cluster of candidates on (nearly) the same spot, alternating above and
    below the points so that neighbouring labels do not overlap."""
    if not points:
        return
    xs = [p[0] for p in points]
    tolerance = 0.02 * max(1.0, max(xs) - min(xs))
    groups: list[tuple[float, float, list[str]]] = []
    for x, y, name in sorted(points, key=lambda p: (p[1], p[0])):
        if groups and groups[-1][1] == y and abs(x - groups[-1][0]) <= tolerance:
            groups[-1][2].append(name)
        else:
            groups.append((x, y, [name]))
    for k, (x, y, names) in enumerate(groups):
        names.sort()
        text = "\n".join(", ".join(names[j : j + 4]) for j in range(0, len(names), 4))
        above = k % 2 == 0
        ax.annotate(
            text,
            (x, y),
            textcoords="offset points",
            xytext=(4, 6 if above else -8),
            va="bottom" if above else "top",
            fontsize=7,
        )
