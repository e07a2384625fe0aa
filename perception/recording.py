"""A continuous force-torque recording with per-sample gesture labels.

Both synthetic recordings (:func:`perception.dataset.generate_recording`) and files read by
:mod:`perception.io` are :class:`Recording` objects; windows for learning are cut from them
(:mod:`perception.windows`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from perception.errors import ParameterError
from perception.gestures import LABELS, Gesture

#: Label index of a sample whose gesture is unknown (a recording without a ``label`` column).
UNLABELLED = -1

Event = tuple[float, float, Gesture]


@dataclass(frozen=True)
class Recording:
    """A recording at a constant rate.

    t_s: ``(N,)`` sample times [s], increasing, constant step; wrench_sensor: ``(N, 6)``
    ``[fx, fy, fz, tx, ty, tz]`` [N, Nm] in ``frame`` ("sensor" normally; "base" when read from
    UR's ``actual_TCP_force``); labels: ``(N,)`` int indices into :data:`LABELS`, or
    :data:`UNLABELLED`; events: ``(onset_s, offset_s, gesture)`` of each contact gesture;
    subject_id: the person (-1 unknown); with_end_effector: None if unknown; source: where the
    data came from ("synthetic", "csv", "mcap", "rtde:ft_raw_wrench", "rtde:actual_TCP_force").
    """

    t_s: np.ndarray
    wrench_sensor: np.ndarray
    labels: np.ndarray
    events: tuple[Event, ...] = ()
    subject_id: int = -1
    with_end_effector: bool | None = None
    source: str = "synthetic"
    frame: str = "sensor"
    name: str = ""
    fs_hz: float = field(default=500.0)
    #: ``(N, 4)`` the robot's motion state per sample (:data:`perception.motion.MOTION_COLUMNS`:
    #: inertial force [N], sensor frame; flange speed [m/s]), or None: forces only.
    motion: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = self.t_s.shape[0]
        if self.t_s.ndim != 1 or n < 2:
            raise ParameterError("t_s", self.t_s.shape, "need a 1-D time axis of >= 2 samples")
        if not np.all(np.diff(self.t_s) > 0.0):
            raise ParameterError("t_s", "not increasing", "sample times must increase")
        if self.wrench_sensor.shape != (n, 6):
            raise ParameterError("wrench_sensor", self.wrench_sensor.shape, f"expected ({n}, 6)")
        if self.labels.shape != (n,):
            raise ParameterError("labels", self.labels.shape, f"expected ({n},)")
        if self.labels.size and (
            self.labels.min() < UNLABELLED or self.labels.max() >= len(LABELS)
        ):
            raise ParameterError("labels", "out of range", f"indices in [-1, {len(LABELS) - 1}]")
        if self.frame not in ("sensor", "base"):
            raise ParameterError("frame", self.frame, "must be 'sensor' or 'base'")
        if self.motion is not None and self.motion.shape != (n, 4):
            raise ParameterError("motion", self.motion.shape, f"expected ({n}, 4)")
        for arr in (self.t_s, self.wrench_sensor, self.labels):
            arr.setflags(write=False)
        if self.motion is not None:
            self.motion.setflags(write=False)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def is_labelled(self) -> bool:
        return bool(np.all(self.labels != UNLABELLED))


def events_from_labels(t_s: np.ndarray, labels: np.ndarray) -> tuple[Event, ...]:
    """Contact events ``(onset_s, offset_s, gesture)`` of the runs of equal contact labels.

    The offset is the time of the run's last sample.
    """
    events: list[Event] = []
    if labels.size == 0:
        return ()
    change = np.flatnonzero(np.diff(labels)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [labels.size]]) - 1
    for a, b in zip(starts, ends, strict=True):
        idx = int(labels[a])
        if idx > 0:
            events.append((float(t_s[a]), float(t_s[b]), Gesture(LABELS[idx])))
    return tuple(events)
