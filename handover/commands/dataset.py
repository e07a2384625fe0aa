"""``handover dataset``: generate a synthetic touch-gesture dataset, or plot one.

Generates ``--subjects`` simulated people, each touching the tool for ``--minutes`` (half with
an end effector, half on the bare flange), and writes one labelled recording per subject and
condition plus ``manifest.json`` (subjects, the subject-wise split, the seed) into ``--out``
(format: docs/touch-data.md). ``--plot FILE`` draws each gesture's windows overlaid per force
axis, like the paper's figure of grouped gestures. With ``--data DIR`` instead of generating,
it reads an existing folder of labelled recordings (for example your own UR5e's) and plots
or summarises that.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from handover.commands.checks import json_text, out_file, out_folder, seed

NAME = "dataset"
HELP = "generate a synthetic touch-gesture dataset (labelled CSV/MCAP + manifest) or plot one"

MAX_SUBJECTS = 500
MAX_MINUTES = 120.0
#: Windows drawn per gesture in the plot.
PLOT_WINDOWS = 30


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--subjects", type=int, default=24, metavar="N", help="people (default 24)")
    parser.add_argument(
        "--minutes", type=float, default=1.0, metavar="M", help="minutes per person (default 1)"
    )
    parser.add_argument("--seed", type=seed, default=0, metavar="S", help="random seed (default 0)")
    parser.add_argument("--out", type=Path, metavar="DIR", help="folder to write the dataset to")
    parser.add_argument(
        "--format", choices=("csv", "mcap"), default="csv", help="recording files (default csv)"
    )
    parser.add_argument(
        "--data", type=Path, metavar="DIR", help="read this dataset folder instead of generating"
    )
    parser.add_argument("--plot", type=Path, metavar="FILE", help="draw the windows per gesture")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _check_args(args: argparse.Namespace) -> None:
    from handover.errors import UserError

    if args.data is None and args.out is None:
        raise UserError("give --out DIR to generate a dataset (or --data DIR to read one)")
    if args.data is not None and args.out is not None:
        raise UserError("--data reads a dataset and --out writes one: give one of them")
    if not 1 <= args.subjects <= MAX_SUBJECTS:
        raise UserError(f"--subjects {args.subjects}: expected 1..{MAX_SUBJECTS}")
    if not (math.isfinite(args.minutes) and 0.1 <= args.minutes <= MAX_MINUTES):
        raise UserError(f"--minutes {args.minutes}: expected 0.1..{MAX_MINUTES:g} per person")
    out_folder(args.out)
    out_file(args.plot, "--plot")


def manifest_split_sizes(n_subjects: int) -> tuple[int, int]:
    """Test and validation subjects that a generated dataset of ``n_subjects`` assigns in its
    manifest (4 and 4 from 12 on)."""
    test = 4 if n_subjects >= 12 else max(1, n_subjects // 4)
    val = test if n_subjects - 2 * test >= 1 else 0
    return test, val


def _generate(args: argparse.Namespace) -> tuple[list[Any], dict[str, Any]]:
    from perception.dataset import assign_subjects, subject_for, subject_recordings
    from perception.dataset_dir import write_dataset_dir

    recordings = []
    for i in range(args.subjects):
        sys.stderr.write(f"\rsubject {i + 1}/{args.subjects}")
        sys.stderr.flush()
        recordings.extend(subject_recordings(args.seed, i, args.minutes))
    sys.stderr.write("\n")
    subjects = [subject_for(args.seed, i) for i in range(args.subjects)]
    test, val = manifest_split_sizes(args.subjects)
    splits = assign_subjects(range(args.subjects), args.seed, test, val)
    manifest = write_dataset_dir(
        args.out, recordings, subjects, splits, args.seed, args.minutes, args.format
    )
    return recordings, {"out": str(args.out), "manifest": str(manifest), "splits": splits}


def plot_windows(windows: Any, path: Path, seed: int = 0) -> None:
    """Draw up to :data:`PLOT_WINDOWS` windows of each gesture overlaid, one row per force axis
    (each window minus its first sample, as the paper's features see it), into ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from perception.gestures import LABELS

    rng = np.random.default_rng(seed)
    colours = ("0.45", "tab:red", "tab:green", "tab:blue", "tab:purple")
    fig, axes = plt.subplots(3, len(LABELS), figsize=(15, 7), sharex=True, sharey="row")
    t_ms = np.arange(windows.x.shape[1]) * 2.0
    for col, label in enumerate(LABELS):
        idx = np.flatnonzero(windows.y == col)
        pick = rng.choice(idx, size=min(PLOT_WINDOWS, idx.size), replace=False)
        axes[0, col].set_title(f"{label.replace('_', ' ')} ({idx.size} windows)")
        for row, axis in enumerate("xyz"):
            ax = axes[row, col]
            for i in pick:
                x = windows.x[i, :, row]
                ax.plot(t_ms, x - x[0], color=colours[col], lw=0.7, alpha=0.45)
            ax.grid(alpha=0.3)
            if col == 0:
                ax.set_ylabel(f"f{axis} - f{axis}[0] [N]")
            if row == 2:
                ax.set_xlabel("time in window [ms]")
    for row in range(3):
        drawn = [np.abs(ln.get_ydata()) for ax in axes[row] for ln in ax.lines]
        if drawn:
            span = max(float(np.percentile(np.concatenate(drawn), 99.95)), 0.5)
            axes[row, 0].set_ylim(-1.1 * span, 1.1 * span)
    fig.suptitle("Force windows per gesture (600 ms, filtered, sensor frame)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    _check_args(args)
    from perception.gestures import LABELS
    from perception.windows import WindowSet, cut_windows

    if args.data is not None:
        from perception.dataset import load_dataset_dir

        recordings = load_dataset_dir(args.data)
        info: dict[str, Any] = {"data": str(args.data)}
    else:
        recordings, info = _generate(args)
    windows = [cut_windows(r) for r in recordings]
    all_windows = WindowSet.concat(windows)
    counts = all_windows.counts()
    minutes = sum(r.duration_s for r in recordings) / 60.0
    summary = {
        **info,
        "recordings": len(recordings),
        "subjects": len({r.subject_id for r in recordings}),
        "minutes": round(minutes, 3),
        "windows_per_label": {label: int(c) for label, c in zip(LABELS, counts, strict=True)},
        "events": int(sum(len(r.events) for r in recordings)),
    }
    if args.plot is not None:
        plot_windows(all_windows, args.plot, args.seed)
        summary["plot"] = str(args.plot)
    if args.json:
        sys.stdout.write(json_text(summary))
    else:
        where = f"wrote {summary['out']}" if "out" in summary else f"read {summary['data']}"
        per = ", ".join(f"{k} {v}" for k, v in summary["windows_per_label"].items())
        print(
            f"{where}: {summary['recordings']} recordings, {summary['subjects']} subjects, "
            f"{minutes:.1f} min, {summary['events']} gestures; windows: {per}"
        )
        if args.plot is not None:
            print(f"plot: {args.plot}")
    return 0
