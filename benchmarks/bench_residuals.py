"""The compensated force of the moving and the still arm, nobody touching: residual bands.

For each seed the controller's own loop (``handover sim-check``'s residual run: nominal
tool, the 1 kg test object identified at the grasp, the shipped transport from home to the
shipped handover pose, then 2 s still there after the bias re-zero) runs on the simulated
arm with ``errors = "ideal"`` and ``"realistic"`` (sim_configs/sensor.toml's ranges), and
with the compensation's learned parts off, the default (the mounting tilt learned at the
grasp) and the default plus the route map learned at start-up. Printed per case: the mean
over the seeds of the RMS of the compensated force's norm in each band (below 5 Hz with the
mean, 5-50 Hz, above 50 Hz, total), at rest and in transport, and the transport's slow
residual per axis (0.2-2.5 Hz, base x, y, z: a real UR5e shows 0.1-0.4 N there). The README's
table is this output.

Run: ``.venv/bin/python benchmarks/bench_residuals.py [seeds]`` (default 10 seeds, 0..9)
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace

import numpy as np
from scipy import signal

from handover.commands.sim_check import episode_residuals, force_bands_n
from handover.world.sim_params import load_sim_params
from robot.compensation import CompensationSettings

BANDS = ("below_5hz", "5_to_50hz", "above_50hz", "total")
LEARNED = {
    "off": CompensationSettings(mounting_tilt=False, route_map=False),
    "tilt (default)": CompensationSettings(),
    "tilt + route map": CompensationSettings(route_map=True),
}
REST_S = 2.0
SLOW_BAND_HZ = (0.2, 2.5)


def _slow_per_axis(force_n: np.ndarray, period_s: float) -> np.ndarray:
    """RMS per axis [N] (3,) of the force in the slow band (zero-phase Butterworth)."""
    b, a = signal.butter(2, SLOW_BAND_HZ, btype="band", fs=1.0 / period_s)
    slow = signal.filtfilt(b, a, force_n - force_n.mean(axis=0), axis=0)
    return np.sqrt(np.mean(slow**2, axis=0))


def main() -> None:
    seeds = range(int(sys.argv[1]) if len(sys.argv) > 1 else 10)
    base = load_sim_params()
    period_s = base.arm.period_s
    print(
        f"residual bands [N], mean over seeds {seeds.start}-{seeds.stop - 1}; "
        f"{time.strftime('%Y-%m-%d')}"
    )
    head = " ".join(f"{b:>10}" for b in BANDS)
    print(f"{'errors':<10} {'learned':<17}| rest {head} | transport {head} | slow x y z")
    for errors in ("ideal", "realistic"):
        params = replace(base, sensor=replace(base.sensor, errors=errors))
        for label, settings in LEARNED.items():
            rest, transport, slow = [], [], []
            for seed in seeds:
                forces = episode_residuals(params, seed, REST_S, compensation=settings)
                rest.append([force_bands_n(forces["rest"], period_s)[b] for b in BANDS])
                transport.append([force_bands_n(forces["transport"], period_s)[b] for b in BANDS])
                slow.append(_slow_per_axis(forces["transport"], period_s))
            r, t, s = np.mean(rest, 0), np.mean(transport, 0), np.mean(slow, 0)
            print(
                f"{errors:<10} {label:<17}| rest "
                + " ".join(f"{v:>10.3f}" for v in r)
                + " | transport "
                + " ".join(f"{v:>10.3f}" for v in t)
                + " | "
                + " ".join(f"{v:.3f}" for v in s),
                flush=True,
            )


if __name__ == "__main__":
    main()
