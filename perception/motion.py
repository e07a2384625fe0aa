"""The robot's motion state as the detector receives it, and the force the motion explains.

The compensated contact force of a moving arm is not zero with nobody touching it: the
controller's model of its tool and object is not exact (an inertial error proportional to
the acceleration), the sensor's filter and latency lag the model (proportional to the
jerk), the cable's hanging loop swings after every acceleration (a slow tug lasting
seconds), the structure vibrates, the cable's pull changes with the pose. All of it follows
the motion. The loop hands the detector, with each sample, the motion state as plain floats
(:data:`MOTION_COLUMNS`, nothing of ``robot/`` needed here):

- ``inertial_fx, inertial_fy, inertial_fz`` [N]: the inertial force the compensation
  subtracted this cycle (the load's mass times the sensor's acceleration, its weight
  excluded), sensor frame;
- ``flange_speed`` [m/s]: the sensor's (flange's) linear speed.

:class:`MotionResidual` turns that stream into :attr:`MotionResidual.explained_n`: the force
magnitude [N] a residual of this motion can reach, an envelope of the motion's own size
(a peak of the inertial force and of the speed decaying over the swing's time,
``decay_s``) times a residual gain per unit. The detector raises its contact gate's floor to
it (docs/detector.md, "A moving arm").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from perception.errors import ParameterError

#: Motion state columns, in order (names of a recording's CSV columns and the episode log's
#: ``/detector/motion`` fields): inertial force [N] (sensor frame), flange speed [m/s].
MOTION_COLUMNS = ("inertial_fx", "inertial_fy", "inertial_fz", "flange_speed")


@dataclass(frozen=True, kw_only=True)
class MotionResidualConfig:
    """How much residual force a motion explains (gains per unit of motion, times in s); the
    detector sets them from its :class:`~perception.detector.DetectorConfig` (``motion_*``)."""

    per_inertial_n: float = 0.25  # [N per N] of the inertial force's decaying peak
    per_speed_n: float = 1.0  # [N per m/s] of the flange speed's decaying peak
    decay_s: float = 1.0  # time constant of the peaks' decay (the hose's swing dies out)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ParameterError(f.name, value, "must be a finite number >= 0")
        if self.decay_s <= 0:
            raise ParameterError("decay_s", self.decay_s, "must be positive")


class MotionResidual:
    """Tracks the force [N] the arm's motion explains, one sample at a time.

    ``update(inertial_fx, inertial_fy, inertial_fz, flange_speed)`` per 500 Hz sample (plain
    floats: the hot path); :attr:`explained_n` is then the force a motion-made residual may
    reach now.
    """

    def __init__(self, config: MotionResidualConfig | None = None, dt_s: float = 0.002) -> None:
        self.config = config or MotionResidualConfig()
        self._decay = math.exp(-dt_s / self.config.decay_s)
        self.reset()

    def reset(self) -> None:
        """The arm at rest, nothing explained."""
        self._inertial_peak_n = 0.0
        self._speed_peak_m_s = 0.0
        self.explained_n = 0.0

    def update(self, fx: float, fy: float, fz: float, speed_m_s: float) -> float:
        """Fold in one sample's motion state; return :attr:`explained_n` [N]."""
        d = self._decay
        inertial = math.sqrt(fx * fx + fy * fy + fz * fz)
        peak = self._inertial_peak_n * d
        self._inertial_peak_n = inertial if inertial > peak else peak
        speed = abs(speed_m_s)
        peak = self._speed_peak_m_s * d
        self._speed_peak_m_s = speed if speed > peak else peak
        cfg = self.config
        self.explained_n = (
            cfg.per_inertial_n * self._inertial_peak_n + cfg.per_speed_n * self._speed_peak_m_s
        )
        return self.explained_n
