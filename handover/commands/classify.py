"""``handover classify``: run the streaming gesture detector over a recorded file.

Reads a recording (CSV ``t,fx,fy,fz[,tx,ty,tz][,label]`` in the sensor frame; an RTDE log, an
MCAP recording, or the ``episode.mcap`` of ``handover demo``, whose compensated contact wrench
``/wrench/contact`` it reads from the controller's start), feeds it sample by sample to
:class:`perception.detector.GestureDetector` with the shipped model (or ``--model PATH``), and
prints the onset/offset events. ``--json`` prints one object::

    {"windows": [{"t_end": s, "label": str, "p": {label: prob}}, ...],
     "events": [{"t": s, "kind": "onset"|"offset", "gesture": str, "confidence": p,
                 "revision": bool}, ...]}

with one window per hop (the classifier's label and probabilities for the window ending at
``t_end``) and times in the file's own seconds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from perception.recording import Recording

from handover.commands.checks import in_file, json_text

NAME = "classify"
HELP = "run the gesture detector over a recording and print its onset/offset events"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--input",
        type=Path,
        required=True,
        metavar="FILE",
        help="recording (CSV, RTDE log, MCAP recording, or a demo's episode.mcap: its contact "
        "wrench)",
    )
    parser.add_argument(
        "--model", type=Path, metavar="PATH", help="model file (default: the shipped model)"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    from perception.detector import GestureDetector
    from perception.gestures import LABELS
    from perception.io import read_recording
    from perception.models.detector_model import DetectorModel, load_default_detector_model

    in_file(args.input, "--input")
    in_file(args.model, "--model")
    model = load_default_detector_model() if args.model is None else DetectorModel.load(args.model)
    recording = _episode_recording(args.input) or read_recording(args.input)
    if recording.frame != "sensor":
        sys.stderr.write(
            f"handover classify: note: {args.input} holds {recording.source} in the "
            f"{recording.frame} frame; the detector was trained on sensor-frame force\n"
        )
    detector = GestureDetector(model)
    windows: list[dict[str, object]] = []
    events: list[dict[str, object]] = []
    n_windows = 0
    motion = recording.motion  # None: forces only, the still arm's behaviour
    samples = zip(recording.t_s.tolist(), recording.wrench_sensor, strict=True)
    for i, (t_s, wrench) in enumerate(samples):
        for e in detector.push(t_s, wrench, None if motion is None else motion[i]):
            events.append(
                {
                    "t": round(e.t_s, 6),
                    "kind": e.kind,
                    "gesture": e.gesture.value,
                    "confidence": round(e.confidence, 4),
                    "revision": e.revision,
                }
            )
        if detector.n_windows != n_windows:
            n_windows = detector.n_windows
            p = detector.last_probabilities
            windows.append(
                {
                    "t_end": round(detector.last_window_t_s, 6),
                    "label": LABELS[int(p.argmax())],
                    "p": {lab: round(float(v), 4) for lab, v in zip(LABELS, p, strict=True)},
                }
            )
    if args.json:
        sys.stdout.write(json_text({"windows": windows, "events": events}))
        return 0
    print(
        f"{args.input}: {recording.duration_s:.2f} s, {len(windows)} windows, {len(events)} events"
    )
    for row in events:
        flag = "  (revision)" if row["revision"] else ""
        print(
            f"{row['t']:10.3f} s  {row['kind']:6s}  {row['gesture']:10s}  "
            f"p={row['confidence']:.2f}{flag}"
        )
    return 0


def _episode_recording(path: Path) -> Recording | None:
    """An episode log (``handover demo``'s ``episode.mcap``) as a recording: the contact
    wrench of the cycles the detector read (``/wrench/contact`` with ``/detector/motion``),
    or None when ``path`` is no episode log (another recording format)."""
    import numpy as np

    from handover.errors import EpisodeFileError
    from handover.record.reader import read_episode
    from perception.recording import UNLABELLED, Recording

    if path.suffix.lower() != ".mcap":
        return None
    try:
        log = read_episode(path)
    except EpisodeFileError:
        return None
    keep = np.isin(log.t_s, log.motion_t_s)
    if keep.sum() < 2:  # a log without motion state: every finite cycle, forces only
        keep = np.all(np.isfinite(log.wrench_contact_sensor), axis=1)
        motion = None
    else:
        motion = log.motion[np.isin(log.motion_t_s, log.t_s[keep])]
    t_s = log.t_s[keep]
    return Recording(
        t_s=t_s,
        wrench_sensor=log.wrench_contact_sensor[keep],
        labels=np.full(t_s.shape[0], UNLABELLED, dtype=np.int64),
        source="episode",
        frame="sensor",
        name=path.stem,
        motion=motion,
    )
