"""Reading and writing recordings: CSV, UR RTDE logs, MCAP.

CSV recordings (:func:`read_csv`, :func:`write_csv`): a header row, then one row per sample
with columns ``t`` [s], ``fx, fy, fz`` [N] and optionally ``tx, ty, tz`` [Nm] (sensor frame),
``label`` (one of :data:`perception.gestures.LABELS`, or its index) and the robot's motion
state ``inertial_fx, inertial_fy, inertial_fz`` [N] (sensor frame), ``flange_speed`` [m/s]
(:data:`perception.motion.MOTION_COLUMNS`, all four or none). Any column order;
other columns are ignored. Time must increase; a rate other than 500 Hz or jittered time
stamps are resampled to 500 Hz (linear for the wrench, previous sample for labels).

UR RTDE logs (:func:`read_rtde_log`): as written by UR's RTDE ``record.py`` (space separated)
or any CSV with a ``timestamp`` or ``time`` column and ``ft_raw_wrench_0..5`` (the raw,
uncompensated sensor-frame reading; preferred) or ``actual_TCP_force_0..5`` (compensated by
the controller and in the BASE frame). ``Recording.source`` and ``Recording.frame`` say which
was used.

Every number is checked before anything uses it: finite, forces within
:data:`MAX_FORCE_N` and torques within :data:`MAX_TORQUE_NM` (far past any wrist sensor's
range), time stamps within :data:`MAX_TIME_S`, increasing, at a rate between
:data:`MIN_RATE_HZ` and :data:`MAX_RATE_HZ`, with no gap over :data:`MAX_GAP_S` and a span of
at most :data:`MAX_SPAN_S` (so resampling never makes more than a few times the file's
samples). Errors in a file raise :class:`perception.errors.RecordingError` naming the file,
the line and the column.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from perception.errors import RecordingError
from perception.gestures import LABELS
from perception.mcap_recording import read_mcap, write_mcap
from perception.motion import MOTION_COLUMNS
from perception.recording import UNLABELLED, Recording, events_from_labels

FS_HZ = 500.0
FORCE_COLUMNS = ("fx", "fy", "fz")
TORQUE_COLUMNS = ("tx", "ty", "tz")
TIME_ALIASES = ("t", "t_s", "time", "timestamp")
RTDE_RAW = tuple(f"ft_raw_wrench_{i}" for i in range(6))
RTDE_TCP = tuple(f"actual_TCP_force_{i}" for i in range(6))
#: Relative tolerance on the sample step within which time stamps count as uniform at 500 Hz.
UNIFORM_TOLERANCE = 0.01
#: The physical bounds of a recording's numbers: force [N] and torque [Nm] per axis (200
#: times the UR5e sensor's range), a time stamp [s] (an epoch time in seconds fits), the
#: median sample rate [Hz], the largest gap between samples [s] and the whole span [s].
MAX_FORCE_N = 10_000.0
MAX_TORQUE_NM = 2_000.0
MAX_TIME_S = 1e10
MIN_RATE_HZ = 50.0
MAX_RATE_HZ = 20_000.0
MAX_GAP_S = 0.1
MAX_SPAN_S = 4 * 3600.0

__all__ = [
    "read_csv",
    "read_mcap",
    "read_recording",
    "read_rtde_log",
    "resample",
    "write_csv",
    "write_mcap",
]


def _rows(path: Path) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """Header cells and ``(line number, cells)`` of each non-blank data row."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise RecordingError(str(path), f"cannot read: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise RecordingError(str(path), f"not a UTF-8 text file (byte offset {exc.start})") from exc
    if "\x00" in text:
        line = text[: text.index("\x00")].count("\n") + 1
        raise RecordingError(str(path), "not a text file (a NUL byte)", line)
    lines = text.splitlines()
    first = next((i for i, line in enumerate(lines) if line.strip()), None)
    if first is None:
        raise RecordingError(str(path), "empty file")
    header_line = lines[first]
    delimiter = next((d for d in (",", "\t", ";") if d in header_line), None)
    if delimiter is None:
        split = [line.split() for line in lines]
    else:
        try:
            split = list(csv.reader(lines, delimiter=delimiter))
        except csv.Error as exc:
            raise RecordingError(str(path), f"not a CSV file ({exc})") from None
    header = [c.strip() for c in split[first]]
    rows = [
        (i + 1, cells)
        for i, cells in enumerate(split)
        if i > first and any(c.strip() for c in cells)
    ]
    return header, rows


def _column(header: list[str], names: Sequence[str]) -> int | None:
    lower = [h.lower() for h in header]
    for name in names:
        if name.lower() in lower:
            return lower.index(name.lower())
    return None


def _numbers(
    path: Path, header: list[str], rows: list[tuple[int, list[str]]], cols: Sequence[int]
) -> np.ndarray:
    out = np.empty((len(rows), len(cols)))
    for r, (line, cells) in enumerate(rows):
        for c, col in enumerate(cols):
            if col >= len(cells):
                raise RecordingError(str(path), "missing cell", line, header[col])
            try:
                value = float(cells[col])
            except ValueError:
                raise RecordingError(
                    str(path), f"not a number: {cells[col].strip()!r}", line, header[col]
                ) from None
            if not math.isfinite(value):
                raise RecordingError(str(path), f"not finite: {cells[col]!r}", line, header[col])
            out[r, c] = value
    return out


def _bound(name: str) -> tuple[float, str]:
    """The largest magnitude a column's value may have, and its unit."""
    key = name.strip().lower()
    if key in TIME_ALIASES:
        return MAX_TIME_S, "s"
    if key in TORQUE_COLUMNS or key in {c.lower() for c in (*RTDE_RAW[3:], *RTDE_TCP[3:])}:
        return MAX_TORQUE_NM, "Nm"
    return MAX_FORCE_N, "N"


def _check_bounds(
    path: Path,
    header: list[str],
    rows: list[tuple[int, list[str]]],
    cols: Sequence[int],
    values: np.ndarray,
) -> None:
    """Refuse a value past its column's physical bound (:func:`_bound`), naming its line."""
    for c, col in enumerate(cols):
        most, unit = _bound(header[col])
        bad = np.flatnonzero(np.abs(values[:, c]) > most)
        if bad.size:
            r = int(bad[0])
            raise RecordingError(
                str(path),
                f"{float(values[r, c])!r} {unit} is past the physical bound of {most:g} {unit}",
                rows[r][0],
                header[col],
            )


def _labels(
    path: Path, header: list[str], rows: list[tuple[int, list[str]]], col: int
) -> np.ndarray:
    index = {name: i for i, name in enumerate(LABELS)}
    out = np.empty(len(rows), dtype=np.int64)
    for r, (line, cells) in enumerate(rows):
        cell = cells[col].strip() if col < len(cells) else ""
        if cell in index:
            out[r] = index[cell]
        elif cell.isdigit() and int(cell) < len(LABELS):
            out[r] = int(cell)
        else:
            raise RecordingError(
                str(path),
                f"unknown label {cell!r}; expected one of {', '.join(LABELS)}",
                line,
                header[col],
            )
    return out


def _check_time(path: Path, t: np.ndarray, rows: list[tuple[int, list[str]]], name: str) -> None:
    if t.size < 2:
        raise RecordingError(str(path), "need at least two samples")
    step = np.diff(t)
    bad = np.flatnonzero(step <= 0.0)
    if bad.size:
        line = rows[int(bad[0]) + 1][0]
        raise RecordingError(str(path), "time does not increase", line, name)
    rate_hz = 1.0 / float(np.median(step))
    if not MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ:
        raise RecordingError(
            str(path),
            f"sampled at {rate_hz:.4g} Hz (median step), expected {MIN_RATE_HZ:g}-"
            f"{MAX_RATE_HZ:g} Hz",
            column=name,
        )
    gap = int(np.argmax(step))
    if step[gap] > MAX_GAP_S:
        raise RecordingError(
            str(path),
            f"time jumps by {step[gap]:.6g} s (from {float(t[gap])!r} to {float(t[gap + 1])!r}); "
            f"a gap of at "
            f"most {MAX_GAP_S:g} s is resampled",
            rows[gap + 1][0],
            name,
        )
    if t[-1] - t[0] > MAX_SPAN_S:
        raise RecordingError(
            str(path), f"spans {t[-1] - t[0]:.6g} s, at most {MAX_SPAN_S:g} s", column=name
        )


def resample(
    t_s: np.ndarray, wrench: np.ndarray, labels: np.ndarray, fs_hz: float = FS_HZ
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t_s, wrench, labels)`` at exactly ``fs_hz``: returned unchanged if the time stamps
    already are uniform at that rate (within 1 %), else interpolated linearly (wrench) and by
    the previous sample (labels) onto ``t_s[0] + k / fs_hz``."""
    step = np.diff(t_s)
    if np.all(np.abs(step * fs_hz - 1.0) <= UNIFORM_TOLERANCE):
        return t_s, wrench, labels
    n = int(math.floor((t_s[-1] - t_s[0]) * fs_hz + 1e-9)) + 1
    grid = t_s[0] + np.arange(n) / fs_hz
    out = np.column_stack([np.interp(grid, t_s, wrench[:, j]) for j in range(wrench.shape[1])])
    prev = np.clip(np.searchsorted(t_s, grid, side="right") - 1, 0, t_s.size - 1)
    return grid, out, labels[prev]


def read_csv(path: str | Path, subject_id: int = -1) -> Recording:
    """A CSV recording (see the module docstring) at 500 Hz, sensor frame."""
    p = Path(path)
    header, rows = _rows(p)
    t_col = _column(header, TIME_ALIASES)
    if t_col is None:
        raise RecordingError(str(p), "missing time column (t)", 1, "t")
    force_cols = []
    for name in FORCE_COLUMNS:
        col = _column(header, (name,))
        if col is None:
            raise RecordingError(str(p), "missing force column", 1, name)
        force_cols.append(col)
    torque_cols = [_column(header, (name,)) for name in TORQUE_COLUMNS]
    if any(c is not None for c in torque_cols) and not all(c is not None for c in torque_cols):
        missing = TORQUE_COLUMNS[[c is None for c in torque_cols].index(True)]
        raise RecordingError(str(p), "torque columns come as tx, ty, tz together", 1, missing)
    if not rows:
        raise RecordingError(str(p), "no data rows", 2)
    motion_cols = [_column(header, (name,)) for name in MOTION_COLUMNS]
    if any(c is not None for c in motion_cols) and not all(c is not None for c in motion_cols):
        missing = MOTION_COLUMNS[[c is None for c in motion_cols].index(True)]
        raise RecordingError(str(p), "motion columns come as all four together", 1, missing)
    cols = force_cols + [c for c in torque_cols if c is not None]
    values = _numbers(p, header, rows, cols)
    _check_bounds(p, header, rows, cols, values)
    wrench = np.zeros((len(rows), 6))
    wrench[:, : values.shape[1]] = values
    if motion_cols[0] is None:
        return _recording(p, header, rows, t_col, wrench, subject_id, "csv", "sensor")
    motion = _numbers(p, header, rows, [c for c in motion_cols if c is not None])
    return _recording(p, header, rows, t_col, wrench, subject_id, "csv", "sensor", motion)


def _recording(
    p: Path,
    header: list[str],
    rows: list[tuple[int, list[str]]],
    t_col: int,
    wrench: np.ndarray,
    subject_id: int,
    source: str,
    frame: str,
    motion: np.ndarray | None = None,
) -> Recording:
    """The checked time column, the optional labels, resampled to 500 Hz, as a Recording
    (with ``motion``, (N, 4), resampled alike, if given)."""
    t_s = _numbers(p, header, rows, [t_col])[:, 0]
    _check_bounds(p, header, rows, [t_col], t_s[:, None])
    _check_time(p, t_s, rows, header[t_col])
    label_col = _column(header, ("label",))
    labels = (
        np.full(len(rows), UNLABELLED, dtype=np.int64)
        if label_col is None
        else _labels(p, header, rows, label_col)
    )
    both = wrench if motion is None else np.hstack((wrench, motion))
    t_s, both, labels = resample(t_s, both, labels)
    events = events_from_labels(t_s, labels) if label_col is not None else ()
    wrench = np.ascontiguousarray(both[:, :6])
    moved = None if motion is None else np.ascontiguousarray(both[:, 6:])
    return Recording(
        t_s, wrench, labels, events, subject_id, None, source, frame, p.stem, motion=moved
    )


def write_csv(path: str | Path, recording: Recording) -> None:
    """Write ``recording`` as CSV: ``t,fx,fy,fz,tx,ty,tz`` and ``label`` if it is labelled.

    Numbers are written with full precision, so :func:`read_csv` returns the same arrays.
    """
    p = Path(path)
    labelled = recording.is_labelled
    motion = recording.motion
    header = ["t", *FORCE_COLUMNS, *TORQUE_COLUMNS]
    header += [*MOTION_COLUMNS] if motion is not None else []
    header += ["label"] if labelled else []
    lines = [",".join(header)]
    t_list = recording.t_s.tolist()
    rows = (
        recording.wrench_sensor if motion is None else np.hstack((recording.wrench_sensor, motion))
    )
    w_list = rows.tolist()
    names = [LABELS[i] for i in recording.labels.tolist()] if labelled else None
    for i, (t, w) in enumerate(zip(t_list, w_list, strict=True)):
        row = ",".join(map(repr, [t, *w]))
        lines.append(f"{row},{names[i]}" if names is not None else row)
    try:
        p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as exc:
        raise RecordingError(str(p), f"cannot write: {exc.strerror or exc}") from exc


def read_rtde_log(path: str | Path, subject_id: int = -1) -> Recording:
    """A UR RTDE log at 500 Hz: ``ft_raw_wrench`` (source ``rtde:ft_raw_wrench``, sensor frame)
    if present, else ``actual_TCP_force`` (source ``rtde:actual_TCP_force``, base frame)."""
    p = Path(path)
    header, rows = _rows(p)
    t_col = _column(header, ("timestamp", "time"))
    if t_col is None:
        raise RecordingError(str(p), "missing time column (timestamp or time)", 1, "timestamp")
    raw = [_column(header, (n,)) for n in RTDE_RAW]
    tcp = [_column(header, (n,)) for n in RTDE_TCP]
    if all(c is not None for c in raw):
        cols, source, frame = raw, "rtde:ft_raw_wrench", "sensor"
    elif all(c is not None for c in tcp):
        cols, source, frame = tcp, "rtde:actual_TCP_force", "base"
    else:
        missing = next(n for n, c in zip(RTDE_RAW, raw, strict=True) if c is None)
        raise RecordingError(str(p), "no ft_raw_wrench_0..5 or actual_TCP_force_0..5", 1, missing)
    if not rows:
        raise RecordingError(str(p), "no data rows", 2)
    wrench_cols = [c for c in cols if c is not None]
    wrench = _numbers(p, header, rows, wrench_cols)
    _check_bounds(p, header, rows, wrench_cols, wrench)
    return _recording(p, header, rows, t_col, wrench, subject_id, source, frame)


def _check_values(p: Path, rec: Recording) -> None:
    """A recording read from MCAP: finite numbers within the physical bounds, a bounded span."""
    for name, values, most, unit in (
        ("t_s", rec.t_s[:, None], MAX_TIME_S, "s"),
        ("force", rec.wrench_sensor[:, :3], MAX_FORCE_N, "N"),
        ("torque", rec.wrench_sensor[:, 3:], MAX_TORQUE_NM, "Nm"),
    ):
        bad = np.flatnonzero(~(np.abs(values) <= most).all(axis=1))  # NaN fails too
        if bad.size:
            i = int(bad[0])
            raise RecordingError(
                str(p),
                f"sample {i} (t = {rec.t_s[i]!r} s): {name} {values[i].tolist()} is not finite "
                f"or past the physical bound of {most:g} {unit}",
            )
    if rec.duration_s > MAX_SPAN_S:
        raise RecordingError(str(p), f"spans {rec.duration_s:.6g} s, at most {MAX_SPAN_S:g} s")


def is_rtde_header(header: Sequence[str]) -> bool:
    """Whether a header names RTDE wrench columns."""
    names = {h.strip() for h in header}
    return RTDE_RAW[0] in names or RTDE_TCP[0] in names


def read_recording(path: str | Path, subject_id: int = -1) -> Recording:
    """Any recording file: ``.mcap``, an RTDE log, or a CSV recording (by content)."""
    p = Path(path)
    if p.suffix.lower() == ".mcap":
        rec = read_mcap(p)
        _check_values(p, rec)
        if subject_id >= 0:
            from dataclasses import replace

            rec = replace(rec, subject_id=subject_id)
        return rec
    try:
        with p.open(encoding="utf-8-sig") as stream:
            first = next((line for line in stream if line.strip()), "")
    except OSError as exc:
        raise RecordingError(str(p), f"cannot read: {exc.strerror or exc}") from exc
    except UnicodeDecodeError:  # the whole file's first bad byte, as every text reader says
        first = ""
    if is_rtde_header(first.replace(",", " ").replace(";", " ").split()):
        return read_rtde_log(p, subject_id)
    return read_csv(p, subject_id)
