"""The files an episode writes: its output folder, the episode log, the summary and timeline."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from handover.commands.checks import json_text


def make_out_dir(out_dir: Path | None, name: str) -> Path:
    """``out_dir``, or a new folder ``runs/<date>-<time>-<name>``."""
    if out_dir is not None:
        out = out_dir
    else:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        out = Path("runs") / f"{stamp}-{name}"
        n = 1
        while out.exists():
            n += 1
            out = Path("runs") / f"{stamp}-{name}-{n}"
    out.mkdir(parents=True, exist_ok=True)
    return out


def open_recorder(out_dir: Path | None, start_method: str | None = None) -> Any:
    """An episode recorder writing ``out_dir/episode.mcap``, or None without a folder.
    ``start_method``: how its writer process starts (see ``EpisodeRecorder``)."""
    if out_dir is None:
        return None
    from handover.record.writer import EpisodeRecorder

    return EpisodeRecorder(out_dir / "episode.mcap", start_method=start_method)


def finish_outputs(out_dir: Path, summary: dict[str, Any], plot: bool = True) -> None:
    """Write ``summary.json`` and (``plot``) the timeline PNG beside the episode's MCAP."""
    (out_dir / "summary.json").write_text(json_text(summary, indent=2))
    if not plot:
        return
    from handover.record.reader import read_episode
    from handover.record.timeline import plot_timeline

    plot_timeline(read_episode(out_dir / "episode.mcap"), out_dir / "timeline.png")
